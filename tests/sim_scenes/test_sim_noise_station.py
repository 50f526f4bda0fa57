"""Depth noise model, registration station, scene API."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from coordar.geometry.camera import backproject
from coordar.geometry.transforms import invert, transform_points
from sim_scenes import build_scene, camera_intrinsics, library, load_model_points, orbit_pose
from sim_scenes.noise import DepthNoise, apply
from sim_scenes.station import capture_references, hemisphere_viewpoints


def _step_depth():
    depth = np.full((120, 160), 0.5, np.float32)
    depth[:, 80:] = 1.2
    depth[:5, :5] = 0.0
    return depth


def test_noise_grows_with_distance_and_drops_edges():
    depth = _step_depth()
    noisy = apply(depth, np.random.default_rng(0), DepthNoise(random_dropout=0.0))
    near, far = noisy[:, 10:70], noisy[:, 90:150]
    err_near = np.std(near[near > 0] - 0.5)
    err_far = np.std(far[far > 0] - 1.2)
    assert 0.0005 < err_near < 0.004 and err_far > 1.6 * err_near
    assert (noisy[:5, :5] == 0).all()  # invalid stays invalid
    edge = noisy[:, 79:81]
    assert (edge == 0).mean() > 0.3 and (noisy[:, 20:60] == 0).mean() == 0.0


def test_noise_deterministic_and_validates():
    depth = _step_depth()
    a = DepthNoise().apply(depth, np.random.default_rng(3))
    b = DepthNoise().apply(depth, np.random.default_rng(3))
    assert np.array_equal(a, b) and a.dtype == np.float32
    assert (a == 0).mean() < 0.05
    with pytest.raises(ValueError, match="millimetres"):
        apply(depth * 1000, np.random.default_rng(0))


def test_hemisphere_viewpoints_spread():
    vp = np.array(hemisphere_viewpoints(16, (20, 70)))
    assert vp.shape == (16, 2)
    assert np.degrees(vp[:, 1]).min() >= 20 and np.degrees(vp[:, 1]).max() <= 70
    dirs = np.stack([np.cos(vp[:, 1]) * np.cos(vp[:, 0]), np.cos(vp[:, 1]) * np.sin(vp[:, 0]),
                     np.sin(vp[:, 1])], 1)
    cos = dirs @ dirs.T - 2 * np.eye(16)
    assert np.degrees(np.arccos(cos.max())) > 10  # no two viewpoints nearly coincide


def test_registration_station_views_have_exact_poses():
    rec = next(o for o in library("test").objects if o.name == "duck")
    views = capture_references(rec, k=4, seed=1, width=320, height=240)
    assert len(views) == 4
    dense = load_model_points(rec, 200_000, seed=0)
    tree = cKDTree(dense)
    for v in views:
        assert v.T_cam_obj is not None and v.T_world_cam is not None
        assert 0.02 < v.mask.mean() < 0.5
        pts, _ = backproject(v.depth, v.K, v.mask)
        d, _ = tree.query(transform_points(invert(v.T_cam_obj), pts))
        assert np.percentile(d, 99) < 1e-3
    centres = np.array([v.T_world_cam[:3, 3] for v in views])
    assert np.linalg.norm(centres[0] - centres[1]) > 0.05


def test_resting_poses_drop_the_object_anew_for_each():
    from coordar.geometry.transforms import rotation_angle

    rec = next(o for o in library("test").objects if o.name == "duck")
    one = capture_references(rec, k=3, seed=3, width=160, height=120)
    views = capture_references(rec, k=5, seed=3, width=160, height=120, resting_poses=2)
    assert len(views) == 5
    # pose 0 (k // 2 + 1 = 3 views) is the one-pose station of 3 views, same seed
    np.testing.assert_allclose(views[0].T_cam_obj, one[0].T_cam_obj, atol=1e-9)
    np.testing.assert_array_equal(views[1].depth, one[1].depth)
    T_world_obj = [v.T_world_cam @ v.T_cam_obj for v in views]
    # one resting pose for views 0-2, a new drop for views 3-4
    for a, b in ((0, 1), (0, 2), (3, 4)):
        np.testing.assert_allclose(T_world_obj[a], T_world_obj[b], atol=1e-6)
    assert np.degrees(rotation_angle(T_world_obj[0], T_world_obj[3])) > 10.0
    # still exact poses: every view's points land on the model
    tree = cKDTree(load_model_points(rec, 100_000, seed=0))
    pts, _ = backproject(views[4].depth, views[4].K, views[4].mask)
    assert np.percentile(tree.query(transform_points(invert(views[4].T_cam_obj), pts))[0], 99) < 2e-3
    assert len(capture_references(rec, k=2, seed=3, width=80, height=60, resting_poses=9)) == 2
    with pytest.raises(ValueError, match="resting_poses"):
        capture_references(rec, k=2, seed=3, width=80, height=60, resting_poses=0)


def test_scene_api_full_frame_view_and_ids():
    lib = library("test")
    scene = build_scene(lib[1], seed=2, distractors=lib.objects[:40])
    try:
        K = camera_intrinsics(320, 240, 50.0)
        view = scene.view(orbit_pose(scene.target_center(), 0.5, 1.0, 0.9), K, 320, 240)
        assert view.rgb.shape == (240, 320, 3) and view.mask.any()
        assert np.allclose(view.T_world_cam @ view.T_cam_obj, scene.object_pose(scene.target))
        assert 2 <= len(scene.distractors) <= 6 and scene.table_id >= 0
        import pybullet as p
        assert p.getNumBodies(physicsClientId=scene.client) >= 2 + len(scene.distractors)
        assert scene.target_center()[2] > 0  # resting on the table top z = 0
    finally:
        scene.close()
