"""Model-free grasp synthesis from reference views, and the gripper's collision geometry."""

import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.transforms import make_transform, transform_points
from graspkit.collision import (
    FINGERTIP_Z_M, PlaneCheck, gripper_min_height, points_in_gripper,
)
from graspkit.grasps import (
    FusedCloud, GraspConfig, flipped, fuse_reference_points, synthesize_grasps,
)

from .conftest import reference_views

BOX = (0.025, 0.02, 0.03)  # half extents (m): 5 x 4 x 6 cm


@pytest.fixture(scope="module")
def box_cloud():
    return fuse_reference_points(reference_views(BOX))


def test_fused_cloud_lies_on_the_box_surface_in_the_object_frame(box_cloud):
    pts = box_cloud.points
    assert len(pts) > 300
    half = np.array(BOX)
    # every point is on the surface: inside the box and near one face
    assert np.all(np.abs(pts) <= half + 0.002)
    assert np.all(np.min(half - np.abs(pts), axis=1) < 0.002)
    np.testing.assert_allclose(box_cloud.extent, 2 * half, atol=0.004)


def test_convention_fused_normals_point_out_of_the_object(box_cloud):
    outward = np.einsum("ij,ij->i", box_cloud.normals, box_cloud.points)
    assert np.mean(outward > 0) > 0.97


def test_candidates_are_antipodal_and_fit_the_opening(box_cloud):
    config = GraspConfig()
    grasps = synthesize_grasps(box_cloud, config)
    assert len(grasps) > 50
    scores = [g.score for g in grasps]
    assert scores == sorted(scores, reverse=True)
    for g in grasps[:50]:
        R = g.T_obj_grip[:3, :3]
        np.testing.assert_allclose(R.T @ R, np.eye(3), atol=1e-9)
        assert g.width_m <= config.max_opening_m - 2 * config.clearance_m
        # on a box the closing axis (gripper y) is a face normal, so the width is one of
        # the box's sides
        y = np.abs(R[:, 1])
        axis = int(np.argmax(y))
        assert y[axis] > np.cos(np.deg2rad(config.friction_cone_deg))
        assert abs(g.width_m - 2 * BOX[axis]) < 0.006
        # the open gripper does not touch the object
        pts_grip = transform_points(np.linalg.inv(g.T_obj_grip), box_cloud.points)
        assert not points_in_gripper(pts_grip, config.max_opening_m).any()


def test_object_too_wide_for_the_gripper_gives_no_candidates():
    cloud = fuse_reference_points(reference_views((0.06, 0.055, 0.05)))  # 12 x 11 x 10 cm
    assert synthesize_grasps(cloud) == []


def test_synthesis_is_deterministic(box_cloud):
    a = synthesize_grasps(box_cloud, GraspConfig(seeds=60))
    b = synthesize_grasps(box_cloud, GraspConfig(seeds=60))
    assert len(a) == len(b) > 0
    for ga, gb in zip(a, b):
        np.testing.assert_array_equal(ga.T_obj_grip, gb.T_obj_grip)


def test_flipped_is_a_half_turn_about_the_approach_and_its_own_inverse():
    T = make_transform(np.eye(3), [0.1, 0.2, 0.3])
    F = flipped(T)
    np.testing.assert_allclose(F[:3, 2], T[:3, 2])
    np.testing.assert_allclose(F[:3, 1], -T[:3, 1])
    np.testing.assert_allclose(F[:3, 3], T[:3, 3])
    np.testing.assert_allclose(flipped(F), T)


def test_gripper_geometry_fingertips_and_palm():
    opening = 0.06
    # a point between the pads is free; one on a finger pad or in the palm is not
    pts = np.array([[0.0, 0.0, 0.0], [0.0, 0.035, 0.0], [0.0, 0.0, -0.06],
                    [0.0, 0.0, FINGERTIP_Z_M + 0.001]])
    np.testing.assert_array_equal(points_in_gripper(pts, opening), [False, True, True, False])
    # top-down at 5 cm height: the fingertips are the lowest point
    T_down = make_transform(np.diag([1.0, -1.0, -1.0]), [0.4, 0.0, 0.05])
    assert gripper_min_height(T_down, opening) == pytest.approx(0.05 - FINGERTIP_Z_M)
    assert PlaneCheck(0.0).gripper_clear(T_down, opening)
    assert not PlaneCheck(0.045).gripper_clear(T_down, opening)


def test_inputs_are_validated():
    with pytest.raises(InputError, match="references"):
        fuse_reference_points([])
    view = reference_views(BOX, k=1)[0]
    from dataclasses import replace
    with pytest.raises(InputError, match="T_cam_obj"):
        fuse_reference_points([replace(view, T_cam_obj=None)])
    with pytest.raises(InputError, match="cloud"):
        synthesize_grasps(FusedCloud(np.zeros((3, 3)), np.ones((3, 3))))


def test_evaluate_grasp_round_trip_and_turning(box_cloud):
    """Re-evaluating a candidate at its own approach reproduces it; turning it about the
    closing axis keeps the closing axis and the width on a box."""
    from graspkit.grasps import evaluate_grasp, turned_toward

    g = synthesize_grasps(box_cloud, GraspConfig(seeds=60))[0]
    same = evaluate_grasp(box_cloud, g, g.T_obj_grip[:3, 2])
    np.testing.assert_allclose(same.T_obj_grip, g.T_obj_grip, atol=1e-9)
    assert same.width_m == pytest.approx(g.width_m)
    z_new = turned_toward(g, g.T_obj_grip[:3, 0], np.deg2rad(10.0))
    assert np.degrees(np.arccos(np.clip(z_new @ g.T_obj_grip[:3, 2], -1, 1))) == \
        pytest.approx(10.0, abs=1e-6)
    turned = evaluate_grasp(box_cloud, g, z_new)
    assert turned is not None
    np.testing.assert_allclose(turned.T_obj_grip[:3, 1], g.T_obj_grip[:3, 1], atol=1e-9)
    assert abs(turned.width_m - g.width_m) < 0.004


def test_normal_space_sampling_favours_small_faces():
    """A flat 6 x 4 x 1 cm box: its rim is a small share of the points but gets a fair share
    of the seeds, so top-down grasps (closing across the rim) are found."""
    from graspkit.grasps import normal_space_sample

    cloud = fuse_reference_points(reference_views((0.03, 0.02, 0.005)))
    rim = np.abs(cloud.normals[:, 2]) < 0.5
    picked = normal_space_sample(cloud.normals, 60, np.random.default_rng(0))
    assert len(set(picked.tolist())) == 60
    assert rim[picked].mean() > 1.5 * rim.mean()
    grasps = synthesize_grasps(cloud)
    top_down = [g for g in grasps if abs(g.T_obj_grip[2, 2]) > 0.9]
    assert top_down and all(abs(g.T_obj_grip[2, 1]) < 0.3 for g in top_down)
