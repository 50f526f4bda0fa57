"""The picture helpers (pose boxes, ROC colours, the generation trace) and first-frame tracking
bookkeeping, on tiny fixtures made by our own code."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from coordar import viz
from coordar.errors import EstimationError, InputError
from coordar.estimator import EstimatorConfig, PoseEstimator
from coordar.geometry.transforms import make_transform
from coordar.nn.mar import reveal_counts
from coordar.nn.model import CoordARConfig, CoordARNet
from coordar.bench.tracking import track_first_frame
from coordar.types import PoseEstimate
from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view

K = np.array([[100.0, 0, 49.5], [0, 100.0, 49.5], [0, 0, 1]])


@pytest.fixture(scope="module")
def views():
    mesh = asymmetric_object()
    ref = render_view(mesh, camera_pose_on_sphere(0, 35))
    T_gt = camera_pose_on_sphere(25, 45, 0.45)
    return ref, render_view(mesh, T_gt), T_gt, np.asarray(mesh.vertices)


def test_convention_box_corner_bits_and_projection():
    corners = viz.box_corners(np.array([[-1.0, -2, -3], [1, 2, 3], [0, 0, 0]]))
    assert np.allclose(corners[0], [-1, -2, -3]) and np.allclose(corners[7], [1, 2, 3])
    assert np.allclose(corners[1], [1, -2, -3]) and np.allclose(corners[2], [-1, 2, -3])
    assert np.allclose(corners[4], [-1, -2, 3])
    # a 10 cm cube 1 m in front of the camera: corner (x=+5 cm, y=+5 cm) lands at u = v = 54.5
    cube = viz.box_corners(np.array([[-0.05, -0.05, -0.05], [0.05, 0.05, 0.05]]))
    T_cam_obj = make_transform(np.eye(3), [0.0, 0.0, 1.0])
    img = viz.draw_pose_box(np.zeros((100, 100, 3), np.uint8), T_cam_obj, K, cube,
                            color=(255, 0, 0), thickness=1, axes=False)
    u = 49.5 + 100 * 0.05 / 0.95  # the near face (z = 0.95 m)
    assert img[int(round(u)), int(round(u)), 0] > 0 and img[50, 50].sum() == 0
    with pytest.raises(InputError, match="corners_obj"):
        viz.draw_pose_box(img, T_cam_obj, K, cube[:4])


def test_roc_to_rgb_background_and_clipping():
    roc = np.zeros((2, 2, 3), np.float32)
    roc[0, 0] = (0.0, 0.5, 1.0)
    roc[1, 1] = (1.5, -0.2, 0.25)
    img = viz.roc_to_rgb(roc)
    assert tuple(img[0, 1]) == (viz.ROC_BACKGROUND_GREY,) * 3
    assert tuple(img[0, 0]) == (0, 128, 255) and tuple(img[1, 1]) == (255, 0, 64)
    with pytest.raises(InputError, match="roc"):
        viz.roc_to_rgb(np.zeros((2, 2)))


def test_layout_helpers_shapes():
    a, b = np.zeros((10, 20, 3), np.uint8), np.zeros((20, 20, 3), np.uint8)
    assert viz.hstack([a, b], pad=2).shape == (10, 20 + 2 + 10, 3)
    assert viz.grid([a, a, a], cols=2, pad=1).shape == (21, 41, 3)
    assert viz.caption(a, ["x", "y"]).shape[1] == 20


@pytest.mark.parametrize("order,temperature", [("random", 0.0), ("raster", 0.0),
                                               ("confidence", 0.0), ("random", 1.0)])
def test_trace_reproduces_the_sampler(views, order, temperature):
    """The trace's loop is MaskedARDecoder.generate's: same ids, same decoded map."""
    ref, query, _, _ = views
    torch.manual_seed(0)
    net = CoordARNet(CoordARConfig.tiny()).eval()
    est = PoseEstimator(net, EstimatorConfig(steps=4, order=order, temperature=temperature,
                                             seed=3))
    pred = est.predict(query, [ref, ref])[1]
    trace = viz.trace_generation(net, [est.crop(ref)] * 2, est.crop(query), steps=4,
                                 order=order, temperature=temperature, seed=3)
    assert len(trace) == 2 and len(trace[1]) == 4
    last = trace[1][-1]
    assert np.array_equal(last.ids, pred.token_ids)
    assert np.allclose(last.probability, pred.token_confidence, atol=1e-6)
    assert np.allclose(last.preview_roc, pred.roc, atol=1e-5)
    counts = np.cumsum(reveal_counts(net.config.num_tokens, 4, "cosine"))
    assert [int(s.known.sum()) for s in trace[1]] == counts.tolist()
    assert all(int(s.new.sum()) == c for s, c in
               zip(trace[1], reveal_counts(net.config.num_tokens, 4, "cosine")))
    picture = viz.token_step_grid(trace[1], cols=2)
    assert picture.ndim == 3 and picture.dtype == np.uint8


class _Truthful:
    """Returns each frame's true pose; checks it was not handed the truth."""

    def __init__(self, truths):
        self.truths = list(truths)

    def estimate(self, query, references):
        assert query.T_cam_obj is None and len(references) == 1
        return PoseEstimate(T_cam_obj=self.truths.pop(0), reference_index=0, confidence=0.9,
                            inlier_ratio=1.0)


class _Refusing:
    def estimate(self, query, references):
        raise EstimationError("no hypothesis")


def test_first_frame_tracking_perfect_and_missed(views):
    ref, query, T_gt, points = views
    queries, truths = [query, None, query], [T_gt, T_gt, T_gt]
    result = track_first_frame(_Truthful([T_gt, T_gt]), ref, queries, truths, points, 0.12)
    s = result.summary()
    assert [f.index for f in result.frames] == [1, 2, 3]
    assert result.frames[1].failure == "not_visible" and not result.frames[1].estimated
    assert s["missed"] == 1 and s["frames"] == 3
    assert s["add_recall"] == pytest.approx(200 / 3) and s["auc_add"] == pytest.approx(200 / 3)
    assert result.frames[0].add_m == pytest.approx(0.0, abs=1e-9)
    assert result.frames[0].angle_from_reference_deg > 10
    data = result.to_json()
    assert data["frames"][1]["add_m"] is None  # inf written as null

    refused = track_first_frame(_Refusing(), ref, [query], [T_gt], points, 0.12).summary()
    assert refused["auc_add"] == 0.0 and refused["missed"] == 1


def test_tracking_bad_arguments(views):
    ref, query, T_gt, points = views
    from dataclasses import replace
    with pytest.raises(InputError, match="reference"):
        track_first_frame(_Refusing(), replace(ref, T_cam_obj=None), [query], [T_gt], points, 0.1)
    with pytest.raises(InputError, match="ground_truth"):
        track_first_frame(_Refusing(), ref, [query, query], [T_gt], points, 0.1)


def test_plot_tracking_with_missed_frames(tmp_path):
    path = viz.plot_tracking([1, 2, 3], [0.05, np.inf, 0.2], [2.0, np.nan, 9.0],
                             [3.0, np.nan, 12.0], [10.0, 20.0, 30.0], tmp_path / "e.png")
    assert (tmp_path / "e.png").stat().st_size > 1000 and path.endswith("e.png")
