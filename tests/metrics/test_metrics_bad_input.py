"""Every metric refuses malformed input with an InputError naming the argument."""

from __future__ import annotations

import numpy as np
import pytest

from coordar.errors import InputError
from coordar.metrics import (
    add, add_or_adds, adds, auc, average_recall, depth_to_distance, evaluate_pose, mspd, mssd,
    mspd_thresholds_px, recall_at_diameter, summarize_errors, visibility_mask, vsd,
)

K = np.array([[64.0, 0.0, 31.5], [0.0, 64.0, 31.5], [0.0, 0.0, 1.0]])
PTS = np.random.default_rng(0).normal(scale=0.03, size=(50, 3))
R, T = np.eye(3), np.array([0.0, 0.0, 0.5])
SQUARE = (np.array([[-0.1, -0.1, 0], [0.1, -0.1, 0], [0.1, 0.1, 0], [-0.1, 0.1, 0]]),
          np.array([[0, 1, 2], [0, 2, 3]]))
DEPTH = np.full((64, 64), 0.5, np.float32)

SHEARED = np.array([[1.0, 0.2, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]])
MIRROR = np.diag([1.0, 1.0, -1.0])
POINT_METRICS = [add, adds, mssd, lambda *a: mspd(*a[:4], K, a[4])]


@pytest.mark.parametrize("metric", POINT_METRICS)
@pytest.mark.parametrize("args, match", [
    ((SHEARED, T, R, T, PTS), "R_est"),
    ((R, T, MIRROR, T, PTS), "R_gt"),
    ((np.eye(4), T, R, T, PTS), "R_est"),
    ((R, [0.0, np.nan, 0.5], R, T, PTS), "t_est"),
    ((R, T, R, [0.0, 0.5], PTS), "t_gt"),
    ((R, T, R, [0.0, 0.0, 500.0], PTS), "millimetres"),
    ((R, T, R, T, PTS[:, :2]), "model_points"),
    ((R, T, R, T, np.zeros((0, 3))), "model_points"),
    ((R, T, R, T, np.vstack([PTS, [np.inf, 0, 0]])), "model_points"),
    ((R, T, R, T, PTS * 1000.0), "millimetres"),
])
def test_point_metrics_refuse(metric, args, match):
    with pytest.raises(InputError, match=match):
        metric(*args)


def test_an_input_error_is_a_value_error():
    with pytest.raises(ValueError):
        add(SHEARED, T, R, T, PTS)


def test_mspd_refuses_bad_intrinsics_and_gt_behind_camera():
    with pytest.raises(InputError, match="K"):
        mspd(R, T, R, T, np.diag([-64.0, 64.0, 1.0]), PTS)
    with pytest.raises(InputError, match="K"):
        mspd(R, T, R, T, K[:2], PTS)
    with pytest.raises(InputError, match="t_gt"):
        mspd(R, T, R, [0.0, 0.0, -0.5], K, PTS)


def test_symmetry_arguments_checked():
    with pytest.raises(InputError, match="symmetries"):
        mssd(R, T, R, T, PTS, symmetries=[])
    with pytest.raises(InputError, match=r"symmetries\[1\]"):
        mssd(R, T, R, T, PTS, symmetries=[np.eye(4), np.diag([1.0, 1.0, -1.0, 1.0])])
    with pytest.raises(InputError, match="symmetries"):
        mssd(R, T, R, T, PTS, symmetries=np.eye(4))
    with pytest.raises(InputError, match="symmetric"):
        add_or_adds(R, T, R, T, PTS, symmetric="False")


@pytest.mark.parametrize("kwargs, match", [
    ({"depth_test": DEPTH * 1000.0}, "millimetres"),
    ({"depth_test": np.zeros((64, 64), np.float32)}, "depth_test"),
    ({"depth_test": DEPTH[0]}, "depth_test"),
    ({"depth_test": np.where(DEPTH > 0, np.nan, 0).astype(np.float32)}, "depth_test"),
    ({"K": np.zeros((3, 3))}, "K"),
    ({"diameter": 0.0}, "diameter"),
    ({"diameter": -0.2}, "diameter"),
    ({"diameter": 150.0}, "millimetres"),
    ({"taus": []}, "taus"),
    ({"taus": [0.1, -0.1]}, "taus"),
    ({"delta": 0.0}, "delta"),
    ({"cost": "linear"}, "cost"),
    ({"mesh": "model.ply"}, "mesh"),
    ({"mesh": (SQUARE[0], SQUARE[1] + 4)}, "triangles"),
])
def test_vsd_refuses(kwargs, match):
    args = {"depth_test": DEPTH, "K": K, "mesh": SQUARE, "diameter": 0.28}
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        vsd(R, T + [0, 0, 0.5], R, T + [0, 0, 0.5], **args)


def test_depth_to_distance_and_visibility_refuse():
    with pytest.raises(InputError, match="millimetres"):
        depth_to_distance(DEPTH * 1000.0, K)
    with pytest.raises(InputError, match="dist_model"):
        visibility_mask(DEPTH, DEPTH[:10], 0.015)
    with pytest.raises(InputError, match="delta"):
        visibility_mask(DEPTH, DEPTH, -1.0)


@pytest.mark.parametrize("call, match", [
    (lambda: recall_at_diameter([], 0.1), "errors_m"),
    (lambda: recall_at_diameter([0.1, np.nan], 0.1), "errors_m"),
    (lambda: recall_at_diameter([0.1, -0.1], 0.1), "errors_m"),
    (lambda: recall_at_diameter([0.1, 0.2], [0.1, 0.1, 0.1]), "diameter_m"),
    (lambda: recall_at_diameter([0.1], 0.0), "diameter_m"),
    (lambda: recall_at_diameter([0.1], 0.1, fraction=-1), "fraction"),
    (lambda: auc([[0.1]]), "errors_m"),
    (lambda: auc([0.1], max_threshold_m=0.0), "max_threshold_m"),
    (lambda: auc([0.1], method="trapezoid"), "method"),
    (lambda: average_recall([0.1, 0.2], [[1.0, 2.0]] * 3), "thresholds"),
    (lambda: average_recall([0.1], [0.0, 1.0]), "thresholds"),
    (lambda: average_recall([0.1], []), "thresholds"),
    (lambda: average_recall(np.zeros((2, 2, 2)), [1.0]), "errors"),
    (lambda: mspd_thresholds_px(0), "image_width"),
    (lambda: mspd_thresholds_px(640.5), "image_width"),
    (lambda: summarize_errors([0.0], [0.0, 0.0], 0.1), "adds_m"),
    (lambda: summarize_errors([0.0], [0.0], 0.1, mspd_px=[1.0]), "image_width"),
    (lambda: summarize_errors([0.0], [0.0], 0.1, mssd_m=[1.0, 2.0]), "mssd_m"),
    (lambda: summarize_errors([0.0], [0.0], 0.1, vsd_errors=[0.0]), "vsd_errors"),
    (lambda: summarize_errors([0.0], [0.0], 0.1, symmetric=[True, False]), "symmetric"),
])
def test_recall_functions_refuse(call, match):
    with pytest.raises(InputError, match=match):
        call()


@pytest.mark.parametrize("kwargs, match", [
    ({"T_est": np.eye(4) * 2}, "T_est"),
    ({"T_gt": np.eye(3)}, "T_gt"),
    ({"diameter": np.nan}, "diameter"),
    ({"symmetric": 1}, "symmetric"),
    ({"K": K}, "image_width"),
    ({"mesh": SQUARE}, "VSD needs"),
    ({"K": K, "image_width": -3}, "image_width"),
])
def test_evaluate_pose_refuses(kwargs, match):
    T_gt = np.eye(4)
    T_gt[2, 3] = 0.5
    args = {"T_est": T_gt, "T_gt": T_gt, "model_points": PTS, "diameter": 0.1}
    args.update(kwargs)
    with pytest.raises(InputError, match=match):
        evaluate_pose(**args)
