"""The evaluation's map from the onboarded frame onto the mesh frame
(:func:`graspkit.onboard.pose_in_mesh_frame` with the truth of :func:`onboard_in_sim`): the true
pose in the onboarded frame lands on the true mesh-frame pose (ADD 0), a wrong estimate keeps
its error, the inverse map does not recover the pose, and a real onboarding's views agree with
the mesh once mapped."""

from dataclasses import replace

import numpy as np
import pytest
from scipy.spatial import cKDTree

from coordar.errors import InputError
from coordar.geometry.camera import backproject
from coordar.geometry.transforms import (
    axis_angle_to_matrix, invert, look_at, make_transform, random_rotation, rotation_angle,
    transform_points,
)
from coordar.metrics import evaluate_pose
from graspkit.onboard import OnboardConfig, WristCamera, onboard_in_sim, pose_in_mesh_frame

#: a 10 x 6 x 4 cm box's corners and face centres, mesh frame (metres)
BOX = np.array([[x, y, z] for x in (-0.05, 0.05) for y in (-0.03, 0.03) for z in (-0.02, 0.02)]
               + [[0.05, 0, 0], [-0.05, 0, 0], [0, 0.03, 0], [0, -0.03, 0], [0, 0, 0.02]])
DIAMETER = float(np.linalg.norm([0.1, 0.06, 0.04]))


@pytest.fixture
def frames():
    """A mesh frame at an arbitrary pose on a table, the onboarded frame as onboarding makes
    it (translation only, at a point off the mesh origin), its truth ``T_mesh_obj`` as
    :func:`onboard_in_sim` computes it, and a camera looking at the object."""
    rng = np.random.default_rng(3)
    T_world_mesh = make_transform(random_rotation(rng), [0.1, -0.05, 0.03])
    T_world_obj = make_transform(np.eye(3), [0.11, -0.04, 0.035])
    T_mesh_obj = invert(T_world_mesh) @ T_world_obj
    T_world_cam = look_at(np.array([0.5, 0.3, 0.4]), T_world_mesh[:3, 3])
    return T_world_mesh, T_world_obj, T_mesh_obj, T_world_cam


def test_convention_true_onboarded_pose_maps_to_true_mesh_pose(frames):
    T_world_mesh, T_world_obj, T_mesh_obj, T_world_cam = frames
    T_cam_obj = invert(T_world_cam) @ T_world_obj          # what a perfect estimate returns
    T_cam_mesh_gt = invert(T_world_cam) @ T_world_mesh
    mapped = pose_in_mesh_frame(T_cam_obj, T_mesh_obj)
    np.testing.assert_allclose(mapped, T_cam_mesh_gt, atol=1e-12)
    errors = evaluate_pose(mapped, T_cam_mesh_gt, BOX, DIAMETER)
    assert errors.add_m < 1e-9
    # unmapped (the onboarded frame taken for the mesh frame) the same estimate is far off
    assert evaluate_pose(T_cam_obj, T_cam_mesh_gt, BOX, DIAMETER).add_m > 0.1 * DIAMETER


def test_inverse_map_does_not_recover_the_pose(frames):
    T_world_mesh, T_world_obj, T_mesh_obj, T_world_cam = frames
    T_cam_obj = invert(T_world_cam) @ T_world_obj
    wrong = T_cam_obj @ T_mesh_obj                          # the map applied the wrong way
    T_cam_mesh_gt = invert(T_world_cam) @ T_world_mesh
    assert np.degrees(rotation_angle(wrong, T_cam_mesh_gt)) > 10.0
    assert evaluate_pose(wrong, T_cam_mesh_gt, BOX, DIAMETER).add_m > 0.1 * DIAMETER


def test_wrong_estimate_keeps_its_error_through_the_map(frames):
    T_world_mesh, T_world_obj, T_mesh_obj, T_world_cam = frames
    T_cam_obj = invert(T_world_cam) @ T_world_obj
    # turned 40 degrees about the object's vertical axis, through the onboarded origin
    turn = make_transform(axis_angle_to_matrix([0, 0, 1], np.deg2rad(40.0)), np.zeros(3))
    T_cam_obj_wrong = T_cam_obj @ turn
    T_cam_mesh_gt = invert(T_world_cam) @ T_world_mesh
    mapped = pose_in_mesh_frame(T_cam_obj_wrong, T_mesh_obj)
    assert np.degrees(rotation_angle(mapped, T_cam_mesh_gt)) == pytest.approx(40.0, abs=1e-6)
    errors = evaluate_pose(mapped, T_cam_mesh_gt, BOX, DIAMETER)
    assert errors.add_m > 0.1 * DIAMETER
    # ADD does not depend on the frame it is computed in: the same in the onboarded frame
    box_obj = transform_points(invert(T_mesh_obj), BOX)
    in_obj = evaluate_pose(T_cam_obj_wrong, T_cam_obj, box_obj, DIAMETER)
    assert errors.add_m == pytest.approx(in_obj.add_m, rel=1e-9)


def test_bad_transforms_refused(frames):
    _, _, T_mesh_obj, _ = frames
    with pytest.raises(InputError, match="T_cam_obj"):
        pose_in_mesh_frame(np.eye(3), T_mesh_obj)
    scaled = np.diag([2.0, 1.0, 1.0, 1.0])
    with pytest.raises(InputError, match="T_mesh_obj"):
        pose_in_mesh_frame(np.eye(4), scaled)


def test_onboarded_views_agree_with_the_mesh_once_mapped():
    """A real onboarding of a test object: each view's masked depth, placed in the mesh frame
    by its mapped pose, lies on the mesh; placed by the unmapped pose, it does not."""
    from sim_scenes.objects import library, load_model_points

    record = library("test").objects[3]
    onboarding, T_mesh_obj = onboard_in_sim(
        record, seed=3, config=OnboardConfig(views=2, candidates=8, min_mask_px=50),
        camera=WristCamera(width=160, height=120))
    surface = cKDTree(load_model_points(record, 8192))
    for view in onboarding.views:
        points_cam, _ = backproject(view.depth, view.K, view.mask)
        mapped = replace(view, T_cam_obj=pose_in_mesh_frame(view.T_cam_obj, T_mesh_obj))
        on_mesh = surface.query(transform_points(invert(mapped.T_cam_obj), points_cam))[0]
        unmapped = surface.query(transform_points(invert(view.T_cam_obj), points_cam))[0]
        # within the depth renderer's and the 8192 points' spacing (about 0.5 mm here)
        assert np.median(on_mesh) < 0.0015 and np.percentile(on_mesh, 90) < 0.0025
        # the onboarded frame is turned about 100 degrees from this object's mesh frame
        assert np.median(unmapped) > 0.003 and np.percentile(unmapped, 90) > 0.007
