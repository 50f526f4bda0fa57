import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.transforms import (
    axis_angle_to_matrix, compose, invert, look_at, make_transform, matrix_to_quaternion_xyzw,
    pose_to_transform, quaternion_xyzw_to_matrix, random_rotation, rotation_angle,
    transform_points, transform_to_pose,
)


def random_T(rng):
    return make_transform(random_rotation(rng), rng.normal(size=3))


def test_invert_round_trip():
    rng = np.random.default_rng(0)
    for _ in range(10):
        T = random_T(rng)
        np.testing.assert_allclose(T @ invert(T), np.eye(4), atol=1e-12)


def test_convention_T_a_c_equals_T_a_b_times_T_b_c():
    rng = np.random.default_rng(1)
    T_a_b, T_b_c = random_T(rng), random_T(rng)
    p_c = rng.normal(size=(5, 3))
    p_b = transform_points(T_b_c, p_c)
    np.testing.assert_allclose(transform_points(compose(T_a_b, T_b_c), p_c),
                               transform_points(T_a_b, p_b), atol=1e-12)


def test_random_rotation_is_proper():
    rng = np.random.default_rng(2)
    for _ in range(20):
        R = random_rotation(rng)
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-12)
        assert np.linalg.det(R) == pytest.approx(1.0)


def test_rotation_angle_of_axis_angle():
    for angle in [0.0, 0.3, 1.5, np.pi - 1e-6]:
        R = axis_angle_to_matrix([1.0, 2.0, -0.5], angle)
        assert rotation_angle(R) == pytest.approx(angle, abs=1e-6)
        assert rotation_angle(np.eye(3), R) == pytest.approx(angle, abs=1e-6)


def test_convention_quaternion_xyzw_round_trip_and_order():
    # 90 degrees about z: xyzw = (0, 0, sin45, cos45)
    q = np.array([0.0, 0.0, np.sin(np.pi / 4), np.cos(np.pi / 4)])
    R = quaternion_xyzw_to_matrix(q)
    np.testing.assert_allclose(R @ [1, 0, 0], [0, 1, 0], atol=1e-12)
    rng = np.random.default_rng(3)
    for _ in range(20):
        R = random_rotation(rng)
        np.testing.assert_allclose(quaternion_xyzw_to_matrix(matrix_to_quaternion_xyzw(R)), R,
                                   atol=1e-10)
    T = random_T(rng)
    np.testing.assert_allclose(pose_to_transform(*transform_to_pose(T)), T, atol=1e-10)


def test_convention_look_at_opencv_axes():
    T_world_cam = look_at(eye=[0, 0, 1.0], target=[0, 0, 0], up=[0, 1, 0])
    # the camera's +z axis points from the eye to the target
    np.testing.assert_allclose(T_world_cam[:3, 2], [0, 0, -1], atol=1e-12)
    # the target is in front of the camera
    p_cam = transform_points(invert(T_world_cam), np.zeros((1, 3)))
    np.testing.assert_allclose(p_cam, [[0, 0, 1.0]], atol=1e-12)


def test_invert_refuses_non_rigid():
    T = np.eye(4)
    T[0, 0] = 2.0
    with pytest.raises(InputError, match="T_a_b"):
        invert(T)
    T = np.eye(4)
    T[1, 1] = -1.0  # reflection
    with pytest.raises(InputError, match="proper rotation"):
        invert(T)
    with pytest.raises(InputError, match="NaN"):
        invert(np.full((4, 4), np.nan))


def test_viewpoint_angle_counts_the_orbit_round_the_object_not_the_roll():
    from coordar.geometry.transforms import viewpoint_angles

    T_a = make_transform(np.eye(3), np.array([0.03, 0.0, 0.7]))  # the object ahead of camera a
    z = np.array([0.0, 0.0, 1.0])
    rolled = make_transform(axis_angle_to_matrix(z, 2.5), np.zeros(3)) @ T_a
    farther = make_transform(np.eye(3), 0.3 * T_a[:3, 3]) @ T_a  # moved back along the ray
    orbits = [T_a @ make_transform(axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), a),
                                   np.zeros(3)) for a in (0.4, 1.9, np.pi)]
    got = viewpoint_angles(np.stack([T_a] * 5), np.stack([rolled, farther, *orbits]))
    np.testing.assert_allclose(got, [0.0, 0.0, 0.4, 1.9, np.pi], atol=1e-7)
    assert rotation_angle(T_a, rolled) == pytest.approx(2.5)  # the roll is a large turn all the same
    assert np.ndim(viewpoint_angles(T_a, orbits[0])) == 0
