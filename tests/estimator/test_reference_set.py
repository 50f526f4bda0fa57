"""ReferenceSet: the references' own work made once, and the same estimates as with a list."""

import numpy as np
import pytest

import coordar.references
from coordar.bench.oracles import GroundTruthRocNet
from coordar.errors import InputError
from coordar.estimator import PoseEstimator
from coordar.references import ReferenceSet
from coordar.selection.config import SelectionConfig
from coordar.types import RGBDView
from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view


def _same(a, b):
    np.testing.assert_array_equal(a.T_cam_obj, b.T_cam_obj)
    assert [h.view for h in a.hypotheses] == [h.view for h in b.hypotheses]
    for ha, hb in zip(a.hypotheses, b.hypotheses):
        np.testing.assert_array_equal(ha.T_cam_obj, hb.T_cam_obj)
        assert ha.score == hb.score or (np.isnan(ha.score) and np.isnan(hb.score))
    assert (a.confidence, a.margin) == (b.confidence, b.margin)


@pytest.mark.parametrize("n_refs", [1, 3])
def test_estimates_with_a_set_are_those_with_the_list(views, n_refs, monkeypatch):
    refs, query, T_gt = views
    mesh = asymmetric_object()
    T_second = camera_pose_on_sphere(200, 30, 0.5)
    queries = [(query, T_gt), (render_view(mesh, T_second), T_second)]
    net = GroundTruthRocNet(resolution=64)
    # the whole search every time: virtual views (one reference) and flips
    est = PoseEstimator(net).with_config(virtual_views=2, early_stop_score=0.0)
    expected = []
    for q, T in queries:
        net.set_ground_truth(T)
        expected.append(est.estimate(q, refs[:n_refs]))
    crops = []
    zoom_in = coordar.references.zoom_in
    monkeypatch.setattr(coordar.references, "zoom_in",
                        lambda *a, **k: crops.append(a[0]) or zoom_in(*a, **k))
    encoded = []
    encode = net.encode_references
    monkeypatch.setattr(net, "encode_references", lambda v: encoded.append(len(v)) or encode(v))
    prepared = ReferenceSet(refs[:n_refs])
    for (q, T), e in list(zip(queries, expected)) * 2:  # each query twice with the set
        net.set_ground_truth(T)
        _same(est.estimate(q, prepared), e)
    # what the network reads of the references made once (one batch: the search is not staged):
    # with one reference, it and its 2 turned and 2 rolled virtual views
    assert encoded == [n_refs + (4 if n_refs == 1 else 0)]
    c = est.config
    turned = prepared.virtual(0, 2, c.virtual_angle_deg) if n_refs == 1 else []
    # each reference view and virtual view cropped once for the four estimates
    assert len(crops) == n_refs + len(turned) == len({id(v) for v in crops})
    assert n_refs > 1 or (len(turned) == 4 and all(any(v is t for v in crops) for t in turned))
    assert prepared.surface(c.selection) is prepared.surface(c.selection)
    assert n_refs > 1 or turned is prepared.virtual(0, 2, c.virtual_angle_deg)
    net.set_ground_truth(T_gt)
    est.estimate(query, refs[:n_refs])  # a list: made for the estimate
    assert len(encoded) == 2


def test_what_a_set_keeps_is_kept_per_setting(views):
    refs, query, _ = views
    prepared = ReferenceSet(refs)
    a, b = SelectionConfig(), SelectionConfig(fused_points=500)
    assert prepared.surface(a) is not prepared.surface(b)
    assert len(prepared.surface(b).cloud) == 500 < len(prepared.surface(a).cloud)
    near = prepared.surface(a).nearest_depths(5)
    assert near is prepared.surface(a).nearest_depths(5) and len(near) == 3
    assert prepared.surface(a).nearest_depths(3) is not near
    # a crop of a view that is not the set's own is made, not kept
    own = prepared.crop(refs[0], 64, 1.4)
    assert prepared.crop(refs[0], 64, 1.4) is own and prepared.crop(refs[0], 32, 1.4) is not own
    assert prepared.crop(query, 64, 1.4) is not prepared.crop(query, 64, 1.4)


def test_a_set_refuses_bad_views_and_skips_unposed_ones(views):
    refs, _, _ = views
    with pytest.raises(InputError, match="at least one"):
        ReferenceSet([])
    with pytest.raises(InputError, match=r"references\[1\]"):
        ReferenceSet([refs[0], "ref.npz"])
    unposed = RGBDView(rgb=refs[1].rgb, depth=refs[1].depth, mask=refs[1].mask, K=refs[1].K)
    prepared = ReferenceSet([refs[0], unposed, refs[2]])
    assert prepared.usable == [0, 2] and list(prepared.skipped) == [1] and len(prepared) == 3
    assert [v is r for v, r in zip(prepared.posed, (refs[0], refs[2]))] == [True, True]
    assert len(ReferenceSet(refs[0])) == 1  # one view alone
