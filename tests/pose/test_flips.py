"""Symmetry flips: half turns about principal axes, and the estimator telling the sides apart."""

import numpy as np
import open3d as o3d
import pytest

from coordar.errors import InputError
from coordar.estimator import EstimatorConfig, PoseEstimator
from coordar.geometry.transforms import (
    axis_angle_to_matrix, make_transform, rotation_angle, transform_points,
)
from coordar.bench.oracles import GroundTruthRocNet
from coordar.pose.flips import FLIP_AXES, distinct_poses, flipped_poses, principal_flips
from tests.synthetic import camera_pose_on_sphere, render_view

SIZE = np.array([0.12, 0.06, 0.035])  # a box: symmetric under a half turn about each axis


CENTER = np.array([0.01, -0.02, 0.03])


def box_points(n: int = 400, seed: int = 0) -> np.ndarray:
    """(8n, 3) points on the surface of the box of SIZE centred at CENTER, mirrored in its
    three planes so that its principal axes are exactly the box's."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-0.5, 0.5, (n, 3)) * SIZE
    face = rng.integers(0, 3, n)
    p[np.arange(n), face] = 0.5 * SIZE[face]
    signs = np.array([[x, y, z] for x in (1, -1) for y in (1, -1) for z in (1, -1)])
    return (p[None] * signs[:, None]).reshape(-1, 3) + CENTER


def test_principal_flips_are_half_turns_about_the_axes_through_the_centroid():
    points = box_points()
    flips = principal_flips(points)
    assert flips.shape == (3, 4, 4)
    center = points.mean(axis=0)
    # ascending variance: the box's short (z), middle (y) and long (x) axes
    for flip, axis in zip(flips, np.eye(3)[[2, 1, 0]]):
        R = flip[:3, :3]
        assert np.isclose(np.degrees(rotation_angle(R)), 180.0, atol=1e-6)
        assert np.allclose(R @ axis, axis, atol=1e-9)  # the axis stays put
        assert np.allclose(transform_points(flip, center[None])[0], center, atol=1e-12)
        assert np.allclose(flip @ flip, np.eye(4), atol=1e-9)  # a half turn undoes itself
        # the symmetric box maps onto itself: every flipped point lies on the box again
        moved = transform_points(flip, points) - CENTER
        assert np.all(np.abs(moved) <= 0.5 * SIZE + 1e-9)


def test_cube_flips_add_the_ten_diagonals_of_the_principal_frame():
    points = box_points()
    principal, cube = principal_flips(points), principal_flips(points, "cube")
    assert cube.shape == (13, 4, 4)
    assert np.allclose(cube[:3], principal)  # the principal axes come first
    center = points.mean(axis=0)
    short, middle, long = np.eye(3)[[2, 1, 0]]  # the principal axes, ascending variance
    expected = [short + middle, short - middle, short + long, short - long, middle + long,
                middle - long, short + middle + long, short + middle - long,
                short - middle + long, -short + middle + long]
    # the eigenvectors' signs are arbitrary, so the diagonals come in some order: match them
    unmatched = list(cube[3:])
    for axis in expected:
        axis = axis / np.linalg.norm(axis)
        k = next(k for k, flip in enumerate(unmatched)
                 if np.allclose(flip[:3, :3] @ axis, axis, atol=1e-9))
        flip = unmatched.pop(k)
        assert np.isclose(np.degrees(rotation_angle(flip[:3, :3])), 180.0, atol=1e-6)
        assert np.allclose(transform_points(flip, center[None])[0], center, atol=1e-12)
    assert not unmatched
    # 13 distinct axes, none a duplicate of another up to sign
    directions = FLIP_AXES["cube"]
    assert np.allclose(np.linalg.norm(directions, axis=1), 1.0)
    cosines = np.abs(directions @ directions.T) - np.eye(13)
    assert cosines.max() < 0.82  # the closest pairs are 35 degrees apart


def test_principal_flips_refuses_too_few_points_and_unknown_axes():
    with pytest.raises(InputError, match="points_obj"):
        principal_flips(np.zeros((2, 3)))
    with pytest.raises(InputError, match="axes"):
        principal_flips(box_points(), "icosahedron")
    with pytest.raises(InputError, match="flip_axes"):
        EstimatorConfig(flip_axes="icosahedron")


def test_only_the_cube_axes_undo_a_half_turn_about_a_diagonal():
    points = box_points()
    T_cam_obj = make_transform(axis_angle_to_matrix(np.array([0.2, 1.0, 0.3]), 0.7),
                               [0.02, -0.01, 0.5])
    query = transform_points(T_cam_obj, box_points(200, seed=1))
    cube = principal_flips(points, "cube")
    wrong = T_cam_obj @ cube[5]  # turned about the diagonal between the short and long axes
    diameter = float(np.linalg.norm(SIZE))
    best_principal = min(np.degrees(rotation_angle(T, T_cam_obj))
                         for T in flipped_poses(wrong, points, query, diameter))
    assert best_principal > 20.0
    poses = flipped_poses(wrong, points, query, diameter, flips=cube)
    errors = [np.degrees(rotation_angle(T, T_cam_obj)) for T in poses]
    assert len(poses) == 13 and errors[5] < 1.0  # the turn about that diagonal undoes it


def test_flipped_poses_recover_the_pose_a_half_turn_away():
    points = box_points()
    T_cam_obj = make_transform(axis_angle_to_matrix(np.array([0.2, 1.0, 0.3]), 0.7),
                               [0.02, -0.01, 0.5])
    query = transform_points(T_cam_obj, box_points(200, seed=1))
    wrong = T_cam_obj @ principal_flips(points)[2]  # the long-axis half turn
    poses = flipped_poses(wrong, points, query, diameter=float(np.linalg.norm(SIZE)))
    assert len(poses) == 3
    errors = [np.degrees(rotation_angle(T, T_cam_obj)) for T in poses]
    assert min(errors) < 1.0 and errors.index(min(errors)) == 2
    assert np.linalg.norm(poses[2][:3, 3] - T_cam_obj[:3, 3]) < 2e-3


def textured_box():
    """A box of SIZE centred at the origin and a texture no half turn leaves in place."""
    mesh = o3d.geometry.TriangleMesh.create_box(*SIZE)
    mesh.translate(-SIZE / 2)

    def texture(p):
        rgb = np.stack([128 + 110 * np.sin(45 * p[:, 0]), 128 + 110 * np.sin(60 * p[:, 1] + 1),
                        128 + 110 * np.sin(70 * p[:, 2] + 0.5)], axis=1)
        return rgb.clip(0, 255).astype(np.uint8)

    return mesh, texture


@pytest.mark.parametrize("axis", [0, 2])
def test_estimator_turns_a_flipped_prediction_the_right_way_round(axis):
    mesh, texture = textured_box()
    reference = render_view(mesh, camera_pose_on_sphere(20, 35), texture=texture)
    T_gt = camera_pose_on_sphere(55, 45, 0.45)
    query = render_view(mesh, T_gt, texture=texture)
    half_turn = make_transform(axis_angle_to_matrix(np.eye(3)[axis], np.pi), np.zeros(3))
    # the network's mistake: an exact ROC map of the object turned half-way round
    net = GroundTruthRocNet(resolution=64)
    net.set_ground_truth(T_gt @ half_turn)
    est = PoseEstimator(net).with_config(virtual_views=0, selector="fused+color")
    plain = est.with_config(symmetry_flips=False).estimate(query, reference)
    assert np.degrees(rotation_angle(plain.T_cam_obj, T_gt)) > 150.0
    flipped = est.estimate(query, reference)
    assert np.degrees(rotation_angle(flipped.T_cam_obj, T_gt)) < 3.0
    assert np.linalg.norm(flipped.T_cam_obj[:3, 3] - T_gt[:3, 3]) < 3e-3
    assert sorted(h.flip for h in flipped.hypotheses) == list(range(14))  # 13 cube axes
    principal = est.with_config(flip_axes="principal").estimate(query, reference)
    assert sorted(h.flip for h in principal.hypotheses) == [0, 1, 2, 3]
    assert np.degrees(rotation_angle(principal.T_cam_obj, T_gt)) < 3.0
    best = max(flipped.hypotheses, key=lambda h: h.score)
    assert best.flip != 0 and np.allclose(best.T_cam_obj, flipped.T_cam_obj)


def test_selectors_blind_to_texture_get_no_flips():
    mesh, texture = textured_box()
    reference = render_view(mesh, camera_pose_on_sphere(20, 35), texture=texture)
    T_gt = camera_pose_on_sphere(55, 45, 0.45)
    query = render_view(mesh, T_gt, texture=texture)
    net = GroundTruthRocNet(resolution=64)
    net.set_ground_truth(T_gt)
    est = PoseEstimator(net).with_config(virtual_views=0)
    for selector in ("miou", "fused", "confidence"):
        out = est.estimate(query, [reference, reference], selector=selector)
        assert [h.flip for h in out.hypotheses] == [0, 0]


def test_distinct_poses_keeps_one_of_each_pose():
    base = make_transform(axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), 0.3), [0.0, 0.0, 0.5])
    near = base @ make_transform(axis_angle_to_matrix(np.array([1.0, 0.0, 0.0]),
                                                      np.radians(2.0)), [0.001, 0.0, 0.0])
    turned = base @ make_transform(axis_angle_to_matrix(np.array([1.0, 0.0, 0.0]),
                                                        np.radians(30.0)), np.zeros(3))
    shifted = base @ make_transform(np.eye(3), [0.01, 0.0, 0.0])  # 10 mm on a 0.1 m object
    assert distinct_poses([base, near, turned, near, shifted], diameter=0.1) == [0, 2, 4]
    assert distinct_poses([], diameter=0.1) == []
