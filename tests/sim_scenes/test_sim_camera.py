"""Renderer conventions: intrinsics, principal point, z-depth, segmentation."""

import numpy as np
import pytest
from scipy.spatial import cKDTree

from coordar.geometry.camera import backproject, intrinsics_from_fov
from coordar.geometry.transforms import invert, look_at, transform_points
from sim_scenes.camera import (
    orbit_pose, projection_matrix, view_matrix, window_intrinsics, zbuffer_to_depth,
)
from sim_scenes.objects import library, load_model_points
from sim_scenes.render import render_target_crop, silhouette_mask
from sim_scenes.scene import build_scene


@pytest.fixture(scope="module")
def scene():
    lib = library("train")
    s = build_scene(lib[3], seed=5, distractors=lib.objects[:50])
    yield s
    s.close()


def _surface_distances(view_depth, mask, K, T_cam_obj, record):
    pts, _ = backproject(view_depth, K, mask)
    pts_obj = transform_points(invert(T_cam_obj), pts)
    dense = load_model_points(record, n=300_000, seed=1)
    d, _ = cKDTree(dense).query(pts_obj)
    return d


@pytest.mark.parametrize("size", [(640, 480), (161, 97)])
def test_convention_backprojected_depth_on_mesh_surface(scene, size):
    """Full frame with the ideal principal point ((W-1)/2, (H-1)/2): every back-projected
    target pixel lies on the mesh surface within 1 mm."""
    w, h = size
    K = intrinsics_from_fov(w, h, 40.0)
    T = orbit_pose(scene.target_center(), 0.45, 0.7, np.deg2rad(50))
    view = scene.view(T, K, w, h)
    assert view.mask.sum() > 50
    d = _surface_distances(view.depth, view.mask, view.K, view.T_cam_obj, scene.target.record)
    assert np.percentile(d, 99) < 1e-3
    assert np.median(d) < 3e-4


def test_convention_offcentre_window_and_crop_exact(scene):
    """A rendered window with an off-centre principal point, and the crop taken from it, have
    exact intrinsics (nearest-neighbour depth keeps points on the surface)."""
    T = orbit_pose(scene.target_center(), 0.5, 2.0, np.deg2rad(35), roll=0.3)
    crop = render_target_crop(scene, T, crop_px=128, render_px=113)
    assert crop is not None and crop.rgb.shape == (128, 128, 3)
    d = _surface_distances(crop.depth, crop.mask, crop.K, crop.T_cam_obj, scene.target.record)
    assert np.percentile(d, 99) < 1e-3


def test_convention_depth_is_z_not_ray_distance(scene):
    """A pixel far from the optical axis: depth equals the z coordinate of its point."""
    K = intrinsics_from_fov(320, 240, 60.0)
    T = look_at([0.0, -0.5, 0.5], [0.0, 0.0, 0.0])
    view = scene.view(T, K, 320, 240)
    table = (view.depth > 0) & ~view.mask
    pts, _ = backproject(view.depth, view.K, table)
    world = transform_points(T, pts)
    on_plane = np.abs(world[:, 2]) < 1e-3  # table top z = 0 (distractors excluded)
    assert on_plane.mean() > 0.7


def test_projection_matrix_rejects_bad_clipping():
    with pytest.raises(ValueError, match="near"):
        projection_matrix(np.diag([100.0, 100.0, 1.0]), 64, 64, 0.5, 0.1)


def test_view_matrix_maps_camera_centre_to_origin():
    T = look_at([0.3, 0.2, 0.5], [0, 0, 0])
    V = view_matrix(T)
    assert np.allclose(V @ np.r_[T[:3, 3], 1.0], [0, 0, 0, 1])
    # a point in front of an OpenCV camera has negative OpenGL z
    p_world = T @ np.array([0, 0, 1.0, 1.0])
    assert (V @ p_world)[2] < 0


def test_zbuffer_round_trip():
    near, far = 0.05, 4.0
    z = np.array([0.1, 0.5, 2.0])
    zb = (far / (far - near)) * (1 - near / z)  # inverse of the documented formula
    assert np.allclose(zbuffer_to_depth(zb, near, far), z, atol=1e-6)
    assert zbuffer_to_depth(np.array([1.0]), near, far)[0] == 0.0


def test_window_intrinsics_frames_points():
    rng = np.random.default_rng(0)
    pts = rng.normal(size=(200, 3)) * 0.03 + [0.05, -0.02, 0.5]
    K = window_intrinsics(pts, 100, 1.5)
    uv = pts[:, :2] / pts[:, 2:] * [K[0, 0], K[1, 1]] + K[:2, 2]
    lo, hi = uv.min(axis=0), uv.max(axis=0)
    assert lo.min() > 0 and hi.max() < 99
    assert max(hi - lo) == pytest.approx(100 / 1.5, rel=1e-6)


def test_silhouette_matches_rendered_mask_when_unoccluded():
    lib = library("train")
    s = build_scene(lib[7], seed=1)  # no distractors
    try:
        K = intrinsics_from_fov(160, 120, 30.0)
        T = orbit_pose(s.target_center(), 0.4, 0.2, np.deg2rad(60))
        view = s.view(T, K, 160, 120)
        from sim_scenes.objects import model_vertices
        from sim_scenes.objects import load_object_mesh
        verts = transform_points(view.T_cam_obj, model_vertices(s.target.record))
        sil = silhouette_mask(verts, load_object_mesh(s.target.record.mesh_path).faces, K,
                              160, 120)
        iou = (sil & view.mask).sum() / (sil | view.mask).sum()
        assert iou > 0.95
    finally:
        s.close()


def test_crop_outside_window_is_rendered_directly_and_exact(scene):
    """With a window no larger than the silhouette, the 1.4x crop box leaves the window and
    the crop window itself is rendered; it is still exact."""
    T = orbit_pose(scene.target_center(), 0.5, 1.2, np.deg2rad(45))
    crop = render_target_crop(scene, T, crop_px=64, render_px=80, window_margin=1.0)
    assert crop is not None and crop.depth.shape == (64, 64)
    m = crop.mask
    rows, cols = np.nonzero(m)
    assert rows.min() > 0 and cols.min() > 0 and rows.max() < 63 and cols.max() < 63
    d = _surface_distances(crop.depth, crop.mask, crop.K, crop.T_cam_obj, scene.target.record)
    assert np.percentile(d, 99) < 1e-3
