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
    from graspkit.grasps import evaluate_grasp

    g = synthesize_grasps(box_cloud, GraspConfig(seeds=60))[0]
    same = evaluate_grasp(box_cloud, g, g.T_obj_grip[:3, 2])
    np.testing.assert_allclose(same.T_obj_grip, g.T_obj_grip, atol=1e-9)
    assert same.width_m == pytest.approx(g.width_m)
    x_axis, z_axis = g.T_obj_grip[:3, 0], g.T_obj_grip[:3, 2]
    z_new = np.cos(np.deg2rad(10.0)) * z_axis + np.sin(np.deg2rad(10.0)) * x_axis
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


def _bar_cloud(half=(0.03, 0.004, 0.004), step=0.001) -> FusedCloud:
    """The surface of a box (a bar along x, centred at the origin), sampled every ``step``,
    with its exact outward face normals."""
    half = np.asarray(half)
    points, normals = [], []
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        gu = np.arange(-half[u], half[u] + 1e-9, step)
        gv = np.arange(-half[v], half[v] + 1e-9, step)
        uu, vv = np.meshgrid(gu, gv, indexing="ij")
        for sign in (-1.0, 1.0):
            p = np.zeros((uu.size, 3))
            p[:, u], p[:, v], p[:, axis] = uu.ravel(), vv.ravel(), sign * half[axis]
            n = np.zeros_like(p)
            n[:, axis] = sign
            points.append(p)
            normals.append(n)
    return FusedCloud(np.concatenate(points), np.concatenate(normals))


def _top_down(cloud: FusedCloud, yaw_deg: float, config: GraspConfig = GraspConfig()):
    """The grasp of ``cloud`` from straight above (gripper z = -z) at its centre, its closing
    axis turned ``yaw_deg`` from the object's y axis about the approach."""
    from graspkit.grasps import GraspCandidate, evaluate_grasp

    a = np.deg2rad(yaw_deg)
    y = np.array([-np.sin(a), np.cos(a), 0.0])
    z = np.array([0.0, 0.0, -1.0])
    seed = GraspCandidate(T_obj_grip=make_transform(np.stack([np.cross(y, z), y, z], 1),
                                                    np.zeros(3)),
                          width_m=0.0, score=0.0, contacts_obj=np.zeros((2, 3)),
                          center_obj=np.zeros(3), depth_m=0.0)
    return evaluate_grasp(cloud, seed, z, config, y_axis=y)


def test_an_oblique_grasp_of_a_bar_has_offset_patches_and_a_square_one_none():
    """Closing 10 degrees off the bar's cross direction, the pads touch its sides at opposite
    ends (the couple that twists a bar in the hand); straight across they face each other."""
    bar = _bar_cloud()
    oblique, square = _top_down(bar, 10.0), _top_down(bar, 0.0)
    assert oblique is not None and square is not None
    assert abs(oblique.patch_offset_m[0]) > 0.006
    assert abs(square.patch_offset_m[0]) < 1e-6
    assert square.width_m == pytest.approx(0.008, abs=1e-6)
    assert square.score > oblique.score


def test_square_up_turns_an_oblique_grasp_across_the_bar():
    from graspkit.grasps import square_up

    bar = _bar_cloud()
    for yaw in (-10.0, 5.0, 12.0):
        oblique = _top_down(bar, yaw)
        turned = square_up(bar, oblique)
        y = turned.T_obj_grip[:3, 1]
        # the closing axis now crosses the bar (object y) within 2 degrees, approach kept
        assert np.degrees(np.arccos(min(1.0, abs(y[1])))) < 2.0, yaw
        np.testing.assert_allclose(turned.T_obj_grip[:3, 2], [0, 0, -1], atol=1e-9)
        assert abs(turned.patch_offset_m[0]) < 0.001
        assert turned.width_m == pytest.approx(0.008, abs=3e-4)


def test_square_up_leaves_a_square_grasp_alone():
    from graspkit.grasps import square_up

    bar = _bar_cloud()
    square = _top_down(bar, 0.0)
    assert square_up(bar, square) is square
    # with a tolerance wider than the obliquity nothing is turned either
    oblique = _top_down(bar, 10.0)
    assert square_up(bar, oblique, GraspConfig(square_tol_m=0.05)) is oblique


def test_finger_margin_keeps_the_fingers_off_surface_between_cloud_samples():
    """A knob 1.5 mm beside the fingertip's edge is missed by the bare finger boxes and
    refused with the finger margin."""
    from dataclasses import replace as dc_replace

    bar = _bar_cloud()
    grasp = _top_down(bar, 0.0)
    fingertip_half_x, knob_y = 0.0088, grasp.preshape_m / 2 + 0.005
    knob = np.array([[fingertip_half_x + 0.0015, s * knob_y, 0.0] for s in (-1.0, 1.0)])
    cloud = FusedCloud(np.vstack([bar.points, knob]),
                       np.vstack([bar.normals, np.tile([0.0, 0.0, 1.0], (2, 1))]))
    assert _top_down(cloud, 0.0, GraspConfig(finger_margin_m=0.0)) is not None
    assert _top_down(cloud, 0.0, dc_replace(GraspConfig(), finger_margin_m=0.002)) is None
