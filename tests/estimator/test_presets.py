"""Named estimator settings and the staged search, with a ground-truth ROC network."""

import numpy as np
import pytest

from coordar.bench.oracles import GroundTruthRocNet
from coordar.errors import InputError
from coordar.estimator import PRESETS, EstimatorConfig, PoseEstimator, preset_config
from coordar.geometry.transforms import axis_angle_to_matrix, rotation_angle


def test_the_default_preset_is_what_estimate_does_with_no_arguments():
    assert set(PRESETS) == {"fast", "default", "thorough"}
    # the bench's methods and the results tables' lines name the same presets (literals there,
    # so that the command line and the tables need not import the estimator)
    from coordar.bench.tables import PRESET_ROLES
    from coordar_cli.commands.bench import PRESET_METHODS

    assert tuple(PRESETS) == PRESET_METHODS == PRESET_ROLES
    assert PRESETS["default"] == EstimatorConfig()
    fast = PRESETS["fast"]
    assert fast.virtual_views == 0 and not fast.symmetry_flips and fast.refine_icp
    thorough = PRESETS["thorough"]
    # thorough is the default's search with every stage always
    assert thorough == EstimatorConfig(early_stop_score=0.0)
    assert thorough.symmetry_flips and thorough.flip_axes == "cube"
    assert thorough.virtual_views == 4
    assert thorough.early_stop_score == 0.0 < PRESETS["default"].early_stop_score
    assert preset_config("fast", steps=4) == EstimatorConfig(virtual_views=0,
                                                              symmetry_flips=False, steps=4)
    with pytest.raises(InputError, match="preset"):
        preset_config("quick")
    with pytest.raises(InputError, match="early_stop_score"):
        EstimatorConfig(early_stop_score=1.5)


def test_from_pretrained_takes_a_preset():
    est = PoseEstimator.from_pretrained(preset="fast", steps=2)
    assert est.config == preset_config("fast", steps=2)
    assert PoseEstimator.from_pretrained().config == EstimatorConfig()
    with pytest.raises(InputError, match="preset"):
        PoseEstimator.from_pretrained(preset="quick")


def _net(T_gt):
    net = GroundTruthRocNet(resolution=64)
    net.set_ground_truth(T_gt)
    return net


def test_the_flips_turn_each_distinct_hypothesis_once(views, served):
    refs, query, T_gt = views
    net = _net(T_gt)
    est = PoseEstimator(net, EstimatorConfig(refine_icp=False, flip_axes="principal",
                                             early_stop_score=0.0))
    # three exact hypotheses, one distinct answer: it is turned about the 3 principal axes once
    same = est.estimate(query, refs)
    assert len(same.hypotheses) == 3 + 3
    assert np.rad2deg(rotation_angle(same.T_cam_obj, T_gt)) < 0.5
    assert all(np.isfinite(h.score) for h in same.hypotheses)
    # references 0 and 1 predict maps turned 40 and 70 degrees off: three distinct answers,
    # each turned about the 3 axes
    preds = est.predict(query, refs)
    for pred, deg in zip(preds[:2], (40.0, 70.0)):
        R = axis_angle_to_matrix(np.array([0.2, 1.0, 0.1]), np.deg2rad(deg))
        pred.roc = (pred.roc - 0.5) @ R.T + 0.5
    est.predict = served(preds, refs)
    out = est.estimate(query, refs)
    flipped = [h for h in out.hypotheses if h.flip]
    assert len(out.hypotheses) == 3 + 9 and len(flipped) == 9
    assert sorted(h.reference_index for h in flipped) == [0, 0, 0, 1, 1, 1, 2, 2, 2]
    assert np.rad2deg(rotation_angle(out.T_cam_obj, T_gt)) < 0.5


def test_a_clearly_right_first_stage_ends_the_search(views):
    refs, query, T_gt = views
    # one reference, exact ROC map: the reference alone gives the pose, scored far above the
    # threshold, so neither its virtual views nor the flips are made
    out = PoseEstimator(_net(T_gt)).estimate(query, refs[0])
    assert [(h.view, h.flip) for h in out.hypotheses] == [(0, 0)]
    assert out.hypotheses[0].score >= EstimatorConfig().early_stop_score
    assert np.rad2deg(rotation_angle(out.T_cam_obj, T_gt)) < 1.0
    assert out.margin == 1.0  # no other answer was on offer
    # several references: the flips are skipped the same way
    out = PoseEstimator(_net(T_gt)).estimate(query, refs)
    assert len(out.hypotheses) == 3 and not any(h.flip for h in out.hypotheses)
    # the threshold at 0 runs every stage
    full = PoseEstimator(_net(T_gt), EstimatorConfig(early_stop_score=0.0))
    assert any(h.flip for h in full.estimate(query, refs).hypotheses)


def test_the_virtual_views_are_rendered_only_when_the_search_reaches_them(views, monkeypatch):
    import coordar.views.virtual as virtual

    class Rendered(Exception):
        pass

    def render(*args, **kwargs):
        raise Rendered

    monkeypatch.setattr(virtual, "virtual_references", render)
    refs, query, T_gt = views
    # exact map: the first stage is clearly right, so its virtual views are never made
    out = PoseEstimator(_net(T_gt)).estimate(query, refs[0])
    assert [h.view for h in out.hypotheses] == [0]
    # every stage runs: they are
    with pytest.raises(Rendered):
        PoseEstimator(_net(T_gt), EstimatorConfig(early_stop_score=0.0)
                      ).estimate(query, refs[0])


def test_a_wrong_first_stage_goes_on_to_the_flips(views, served):
    refs, query, T_gt = views
    # every reference's map names the pose turned half-way round: the first stage is wrong and
    # scores below the threshold, so the flips run and turn it back
    est = PoseEstimator(_net(T_gt), EstimatorConfig(flip_axes="principal"))
    preds = est.predict(query, refs)
    R = axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), np.pi)
    for pred in preds:
        pred.roc = np.where(pred.valid[..., None], (pred.roc - 0.5) @ R.T + 0.5, pred.roc)
    est.predict = served(preds, refs)
    out = est.estimate(query, refs)
    first = [h for h in out.hypotheses if not h.flip]
    assert max(h.score for h in first) < est.config.early_stop_score
    assert any(h.flip for h in out.hypotheses)
    assert out.T_cam_obj is not None and out.hypotheses[int(np.argmax(
        [h.score for h in out.hypotheses]))].flip > 0
