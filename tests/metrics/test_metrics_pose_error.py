"""ADD, ADD-S, ADD(-S), MSSD, MSPD on hand-built cases with known answers."""

from __future__ import annotations

import numpy as np
import pytest

from coordar.geometry.transforms import axis_angle_to_matrix, make_transform, random_rotation
from coordar.metrics.pose_error import add, add_or_adds, adds, mspd, mssd

K = np.array([[500.0, 0.0, 320.0], [0.0, 500.0, 240.0], [0.0, 0.0, 1.0]])
T_GT = np.array([0.02, -0.01, 0.6])


def cylinder_rings(radius=0.03, height=0.1, n_around=36, n_rings=5) -> np.ndarray:
    """Points on a cylinder's side about the z axis: n_rings rings of n_around equal steps."""
    a = np.arange(n_around) * 2 * np.pi / n_around
    z = np.linspace(-height / 2, height / 2, n_rings)
    aa, zz = np.meshgrid(a, z)
    return np.stack([radius * np.cos(aa), radius * np.sin(aa), zz], -1).reshape(-1, 3)


def box_grid(half=(0.05, 0.03, 0.02), n=5) -> np.ndarray:
    """A regular n^3 grid filling a box (corners included)."""
    axes = [np.linspace(-h, h, n) for h in half]
    return np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)


def adds_brute_force(R_est, t_est, R_gt, t_gt, pts) -> float:
    """The obvious O(N^2) ADD-S: every pair of points."""
    e = pts @ R_est.T + t_est
    g = pts @ R_gt.T + t_gt
    d = np.linalg.norm(g[:, None, :] - e[None, :, :], axis=-1)  # (N_gt, N_est)
    return float(d.min(axis=1).mean())


def test_identity_pose_scores_zero_everywhere():
    pts = box_grid()
    R = axis_angle_to_matrix([1, 1, 0], 0.4)
    assert add(R, T_GT, R, T_GT, pts) == pytest.approx(0.0, abs=1e-12)
    assert adds(R, T_GT, R, T_GT, pts) == pytest.approx(0.0, abs=1e-12)
    assert mssd(R, T_GT, R, T_GT, pts) == pytest.approx(0.0, abs=1e-12)
    assert mspd(R, T_GT, R, T_GT, K, pts) == pytest.approx(0.0, abs=1e-9)


def test_rotation_about_cylinder_axis_has_adds_zero_but_add_positive():
    r, n = 0.03, 36
    pts = cylinder_rings(radius=r, n_around=n)
    angle = 5 * 2 * np.pi / n  # five ring steps: every point lands on another one
    R_gt = np.eye(3)
    R_est = axis_angle_to_matrix([0, 0, 1], angle)
    expected_add = 2 * r * np.sin(angle / 2)  # chord length, the same for every point
    assert add(R_est, T_GT, R_gt, T_GT, pts) == pytest.approx(expected_add, rel=1e-12)
    assert adds(R_est, T_GT, R_gt, T_GT, pts) == pytest.approx(0.0, abs=1e-12)
    # Half a ring step: every point lands midway, half a step's chord from its neighbours.
    half_step = np.pi / n
    R_half = axis_angle_to_matrix([0, 0, 1], 5 * 2 * np.pi / n + half_step)
    assert adds(R_half, T_GT, R_gt, T_GT, pts) == pytest.approx(
        2 * r * np.sin(half_step / 2), rel=1e-9)
    assert add(R_half, T_GT, R_gt, T_GT, pts) > 10 * adds(R_half, T_GT, R_gt, T_GT, pts)


def test_add_or_adds_follows_the_symmetry_flag():
    pts = cylinder_rings()
    R_est = axis_angle_to_matrix([0, 0, 1], 2 * np.pi / 6)
    args = (R_est, T_GT, np.eye(3), T_GT, pts)
    assert add_or_adds(*args, symmetric=False) == add(*args)
    assert add_or_adds(*args, symmetric=True) == adds(*args)


def test_pure_translation_gives_its_length_as_add_and_mssd():
    pts = box_grid()
    R = axis_angle_to_matrix([0.3, 1, 0.2], 1.1)
    offset = np.array([0.003, -0.004, 0.012])  # 13 mm
    args = (R, T_GT + offset, R, T_GT, pts)
    assert add(*args) == pytest.approx(0.013, rel=1e-12)
    assert mssd(*args) == pytest.approx(0.013, rel=1e-12)
    assert adds(*args) <= add(*args) + 1e-12


def test_mspd_of_a_sideways_translation_is_focal_times_shift_over_nearest_depth():
    """Shifting by dx at unchanged depth moves each point by fx dx / z; the nearest moves most."""
    pts = box_grid()
    dx = 0.01
    args = (np.eye(3), T_GT + [dx, 0, 0], np.eye(3), T_GT, K, pts)
    z_near = T_GT[2] - 0.02
    assert mspd(*args) == pytest.approx(K[0, 0] * dx / z_near, rel=1e-12)


def test_convention_t_is_the_object_origin_in_the_camera():
    """p_cam = R p_obj + t: the object origin projects to K t whatever the rotation."""
    origin = np.zeros((1, 3))
    rng = np.random.default_rng(0)
    R_gt, R_est = random_rotation(rng), random_rotation(rng)
    t_gt, t_est = np.array([0.0, 0.0, 1.0]), np.array([0.1, 0.0, 1.0])
    assert mspd(R_est, t_est, R_gt, t_gt, K, origin) == pytest.approx(50.0, rel=1e-12)
    assert add(R_est, t_est, R_gt, t_gt, origin) == pytest.approx(0.1, rel=1e-12)


def test_mssd_and_mspd_use_the_symmetries():
    """A box is unchanged by a half turn about z: that estimate is perfect only with symmetries."""
    half = (0.05, 0.03, 0.02)
    pts = box_grid(half)
    S = make_transform(axis_angle_to_matrix([0, 0, 1], np.pi), np.zeros(3))
    R_gt = axis_angle_to_matrix([1, 0, 0], 0.3)
    R_est = R_gt @ S[:3, :3]
    args = (R_est, T_GT, R_gt, T_GT)
    # Without symmetries, the corners move by twice their distance from the z axis.
    assert mssd(*args, pts) == pytest.approx(2 * np.hypot(half[0], half[1]), rel=1e-12)
    assert mssd(*args, pts, symmetries=[np.eye(4), S]) == pytest.approx(0.0, abs=1e-12)
    assert mspd(*args, K, pts) > 50.0
    assert mspd(*args, K, pts, symmetries=[np.eye(4), S]) == pytest.approx(0.0, abs=1e-9)


def test_mspd_of_an_estimate_behind_the_camera_is_infinite():
    pts = box_grid()
    assert mspd(np.eye(3), [0, 0, -0.6], np.eye(3), T_GT, K, pts) == np.inf


def test_translation_may_be_a_column_vector():
    pts = box_grid()
    assert add(np.eye(3), (T_GT + 0.01).reshape(3, 1), np.eye(3), T_GT.reshape(1, 3), pts) == \
        pytest.approx(0.01 * np.sqrt(3), rel=1e-12)


@pytest.mark.parametrize("seed", range(5))
def test_kdtree_adds_matches_brute_force(seed):
    rng = np.random.default_rng(seed)
    pts = rng.normal(scale=0.04, size=(300, 3))
    R_gt, R_est = random_rotation(rng), random_rotation(rng)
    t_gt = np.array([0.0, 0.0, 0.7]) + rng.normal(scale=0.05, size=3)
    t_est = t_gt + rng.normal(scale=0.02, size=3)
    fast = adds(R_est, t_est, R_gt, t_gt, pts)
    assert fast == pytest.approx(adds_brute_force(R_est, t_est, R_gt, t_gt, pts), rel=1e-12)
    assert 0 < fast <= add(R_est, t_est, R_gt, t_gt, pts)
