"""VSD on synthetic depth maps whose visibility pattern is known pixel by pixel.

The scene: a 64x64 camera (f = 64 px, principal point between the central pixels) and a
0.5 m square facing it at 1 m, which covers columns 16..47 and rows 16..47 (32 x 32 pixels).
"""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from coordar.geometry.transforms import axis_angle_to_matrix, make_transform
from coordar.metrics.render import MeshDepthRenderer
from coordar.metrics.thresholds import BOP19_VSD_TAUS
from coordar.metrics.vsd import depth_to_distance, visibility_mask, vsd

W = H = 64
K = np.array([[64.0, 0.0, 31.5], [0.0, 64.0, 31.5], [0.0, 0.0, 1.0]])
I3 = np.eye(3)
T_GT = np.array([0.0, 0.0, 1.0])
SQUARE = (np.array([[-0.25, -0.25, 0], [0.25, -0.25, 0], [0.25, 0.25, 0], [-0.25, 0.25, 0]]),
          np.array([[0, 1, 2], [0, 2, 3]]))
WALL = (SQUARE[0] * 200.0, SQUARE[1])  # 100 m wide: fills the whole image
GT_COLS = slice(16, 48)
GT_ROWS = slice(16, 48)


def ray_lengths() -> np.ndarray:
    v, u = np.mgrid[0:H, 0:W]
    return np.sqrt(1 + ((u - 31.5) / 64) ** 2 + ((v - 31.5) / 64) ** 2)


def test_depth_to_distance_scales_by_the_ray_length():
    depth = np.full((H, W), 2.0, np.float32)
    depth[0, 0] = 0.0
    dist = depth_to_distance(depth, K)
    np.testing.assert_allclose(dist[1:, 1:], 2.0 * ray_lengths()[1:, 1:], rtol=1e-12)
    assert dist[0, 0] == 0.0
    assert dist[32, 32] == pytest.approx(2.0 * np.sqrt(1 + 2 * (0.5 / 64) ** 2))


def test_visibility_mask_truth_table():
    """Visible: rendered and (within delta behind the test surface, in front of it, or no test)."""
    test = np.array([1.0, 1.0, 1.0, 0.0, 1.0])
    model = np.array([1.01, 1.02, 0.5, 3.0, 0.0])
    np.testing.assert_array_equal(visibility_mask(test, model, 0.015),
                                  [True, False, True, True, False])


def test_identity_pose_scores_zero():
    box = o3d.geometry.TriangleMesh.create_box(0.1, 0.08, 0.06)
    box.translate((-0.05, -0.04, -0.03))
    R = axis_angle_to_matrix([1, 2, 3], 0.5)
    T = np.array([0.0, 0.0, 0.4])
    depth_test = MeshDepthRenderer.from_mesh(box).render(make_transform(R, T), K, W, H)
    depth_test[depth_test == 0] = 2.0  # a wall behind
    errors = vsd(R, T, R, T, depth_test, K, box, diameter=0.14)
    np.testing.assert_array_equal(errors, np.zeros(len(BOP19_VSD_TAUS)))


def test_half_occluded_object_with_a_sideways_estimate():
    """An occluder hides the left half of the image; the estimate is shifted 0.125 m right.

    Ground truth visible: columns 32..47 (16 x 32 px). The estimate covers columns 24..55:
    24..31 are hidden, 32..47 match the surface, 48..55 lie in front of the far wall. So
    V_gt & V_est = 16 columns, V_gt | V_est = 24 columns, at equal depth: e = 8 / 24 = 1/3.
    """
    depth_test = np.full((H, W), 3.0, np.float32)  # far wall
    depth_test[GT_ROWS, GT_COLS] = 1.0  # the object itself
    depth_test[:, :32] = 0.5  # occluder over the left half
    t_est = T_GT + [0.125, 0.0, 0.0]
    errors = vsd(I3, t_est, I3, T_GT, depth_test, K, SQUARE, diameter=0.7)
    np.testing.assert_allclose(errors, np.full(10, 1.0 / 3.0), rtol=1e-12)


def test_missing_test_depth_counts_as_visible():
    """BOP19: where the sensor returned nothing (0), a rendered model counts as visible.

    Ground truth covers columns 16..47, all with missing test depth; the estimate covers
    24..55 (48..55 in front of the wall). Union 40 columns, intersection 24: e = 16/40.
    """
    depth_test = np.full((H, W), 3.0, np.float32)
    depth_test[GT_ROWS, GT_COLS] = 0.0
    assert vsd(I3, T_GT, I3, T_GT, depth_test, K, SQUARE, diameter=0.7) == pytest.approx(
        np.zeros(10), abs=1e-12)
    errors = vsd(I3, T_GT + [0.125, 0, 0], I3, T_GT, depth_test, K, SQUARE, diameter=0.7)
    np.testing.assert_allclose(errors, np.full(10, 0.4), rtol=1e-12)


def test_depth_offset_fails_small_taus_only():
    """A wall 11 mm too far: |dD| / d = 0.11..0.134 (ray lengths 1..1.22), within delta."""
    depth_test = np.ones((H, W), np.float32)
    t_est = T_GT + [0.0, 0.0, 0.011]
    errors = vsd(I3, t_est, I3, T_GT, depth_test, K, WALL, diameter=0.1)
    np.testing.assert_allclose(errors, [1, 1, 0, 0, 0, 0, 0, 0, 0, 0], atol=1e-12)
    # The linear cost averages min(1, |dD| / (tau d)) over the image instead.
    linear = vsd(I3, t_est, I3, T_GT, depth_test, K, WALL, diameter=0.1, cost="tlinear")
    rel = 0.011 * ray_lengths() / 0.1
    expected = [np.minimum(1.0, rel / tau).mean() for tau in BOP19_VSD_TAUS]
    np.testing.assert_allclose(linear, expected, rtol=1e-4)


def test_estimate_behind_the_test_surface_still_counts_where_gt_is_visible():
    """24 mm behind the surface is beyond delta, yet V_est includes V_gt where rendered."""
    depth_test = np.ones((H, W), np.float32)
    t_est = T_GT + [0.0, 0.0, 0.024]  # |dD| / d = 0.12..0.146 with d = 0.2
    errors = vsd(I3, t_est, I3, T_GT, depth_test, K, WALL, diameter=0.2)
    np.testing.assert_allclose(errors, [1, 1, 0, 0, 0, 0, 0, 0, 0, 0], atol=1e-12)


def test_invisible_ground_truth_and_estimate_score_one():
    depth_test = np.full((H, W), 0.5, np.float32)  # an occluder in front of everything
    errors = vsd(I3, T_GT + [0.01, 0, 0], I3, T_GT, depth_test, K, SQUARE, diameter=0.7)
    np.testing.assert_array_equal(errors, np.ones(10))


def test_renderer_and_mesh_inputs_agree():
    depth_test = np.full((H, W), 3.0, np.float32)
    depth_test[:, :32] = 0.5
    args = (I3, T_GT + [0.05, 0.02, 0.01], I3, T_GT, depth_test, K)
    a = vsd(*args, SQUARE, diameter=0.7)
    b = vsd(*args, MeshDepthRenderer(*SQUARE), diameter=0.7)
    np.testing.assert_array_equal(a, b)
    assert 0 < a.min() <= a.max() <= 1
