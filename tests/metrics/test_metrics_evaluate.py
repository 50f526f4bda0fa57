"""evaluate_pose on 4x4 poses and summarize over samples."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from coordar.geometry.transforms import axis_angle_to_matrix, make_transform
from coordar.metrics.evaluate import PoseErrors, evaluate_pose, summarize
from coordar.metrics.pose_error import add, adds, mspd, mssd
from coordar.metrics.render import MeshDepthRenderer

W, H = 80, 60
K = np.array([[80.0, 0.0, 39.5], [0.0, 80.0, 29.5], [0.0, 0.0, 1.0]])
SIZE = np.array([0.1, 0.06, 0.04])
DIAMETER = float(np.linalg.norm(SIZE))


@pytest.fixture(scope="module")
def box():
    mesh = o3d.geometry.TriangleMesh.create_box(*SIZE)
    mesh.translate(-SIZE / 2)
    points = np.random.default_rng(0).uniform(-SIZE / 2, SIZE / 2, size=(500, 3))
    return mesh, points


def scene(mesh, T_gt):
    depth = MeshDepthRenderer.from_mesh(mesh).render(T_gt, K, W, H)
    depth[depth == 0] = 1.5  # a wall behind
    return depth


T_GT = make_transform(axis_angle_to_matrix([1, 1, 0], 0.6), [0.01, 0.0, 0.5])


def test_perfect_estimate_scores_one_hundred_percent(box):
    mesh, points = box
    depth = scene(mesh, T_GT)
    e = evaluate_pose(T_GT, T_GT, points, DIAMETER, K=K, mesh=mesh, depth_test=depth)
    assert e.add_m == pytest.approx(0, abs=1e-12) and e.mssd_m == pytest.approx(0, abs=1e-12)
    assert e.image_width == W and e.vsd.shape == (10,) and not e.vsd.any()
    out = summarize([e, e])
    assert out["num_samples"] == 2
    assert out["ar"] == pytest.approx(100.0) and out["add_recall"] == 100.0


def test_errors_match_the_underlying_metrics(box):
    mesh, points = box
    T_est = T_GT @ make_transform(axis_angle_to_matrix([0, 0, 1], 0.05), [0.004, 0, 0])
    e = evaluate_pose(T_est, T_GT, points, DIAMETER, symmetric=True, K=K, image_width=W)
    poses = (T_est[:3, :3], T_est[:3, 3], T_GT[:3, :3], T_GT[:3, 3])
    assert e.add_m == add(*poses, points)
    assert e.adds_m == adds(*poses, points)
    assert e.add_or_adds_m == e.adds_m
    assert e.mssd_m == mssd(*poses, points)
    assert e.mspd_px == mspd(*poses, K, points)
    assert e.vsd is None
    assert "ar_vsd" not in summarize([e]) and "ar_mspd" in summarize([e])


def test_missing_estimate_fails_everything(box):
    mesh, points = box
    depth = scene(mesh, T_GT)
    miss = evaluate_pose(None, T_GT, points, DIAMETER, K=K, mesh=mesh, depth_test=depth)
    hit = evaluate_pose(T_GT, T_GT, points, DIAMETER, K=K, mesh=mesh, depth_test=depth)
    out = summarize([miss, hit])
    for key in ("add_recall", "adds_recall", "auc_add", "ar_vsd", "ar_mssd", "ar_mspd", "ar"):
        assert out[key] == pytest.approx(50.0), key


def test_known_translation_offset_gives_the_expected_auc(box):
    """1 cm along the optical axis: ADD = 1 cm, AUC = 1 - 0.01 / 0.1 = 90 %."""
    _, points = box
    T_est = T_GT.copy()
    T_est[2, 3] += 0.01
    e = evaluate_pose(T_est, T_GT, points, DIAMETER)
    assert e.add_m == pytest.approx(0.01, rel=1e-12)
    out = summarize([e] * 3)
    assert out["auc_add"] == pytest.approx(90.0)
    assert out["add_recall"] == 100.0  # 1 cm < 0.1 x 12.3 cm


def test_summarize_refuses_non_errors():
    from coordar.errors import InputError
    with pytest.raises(InputError, match="errors"):
        summarize([])
    with pytest.raises(InputError, match="errors"):
        summarize([{"add_m": 0.0}])
    assert isinstance(PoseErrors(0.0, 0.0, 0.1), PoseErrors)
