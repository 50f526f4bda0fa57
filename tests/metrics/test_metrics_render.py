"""Depth rendering by raycasting: z-depth convention, pixel coverage, round trip, bad input."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from coordar.errors import InputError
from coordar.geometry.camera import backproject
from coordar.geometry.transforms import axis_angle_to_matrix, invert, make_transform
from coordar.metrics.render import MeshDepthRenderer, mesh_arrays, render_depth

W, H = 64, 48
K = np.array([[64.0, 0.0, 31.5], [0.0, 64.0, 23.5], [0.0, 0.0, 1.0]])


def square(half: float) -> tuple[np.ndarray, np.ndarray]:
    """A square in the object's z = 0 plane, side 2 * half metres, two triangles."""
    v = np.array([[-half, -half, 0], [half, -half, 0], [half, half, 0], [-half, half, 0]], float)
    return v, np.array([[0, 1, 2], [0, 2, 3]])


def centred_box(size=(0.1, 0.06, 0.04)) -> o3d.geometry.TriangleMesh:
    mesh = o3d.geometry.TriangleMesh.create_box(*size)
    mesh.translate(-np.asarray(size) / 2.0)
    return mesh


def test_convention_depth_is_z_not_ray_length():
    """A fronto-parallel plane at z = 1 m reads 1 m in every pixel, corners included."""
    v, f = square(50.0)
    depth = render_depth(v, f, make_transform(np.eye(3), [0, 0, 1.0]), K, W, H)
    assert depth.shape == (H, W) and depth.dtype == np.float32
    np.testing.assert_allclose(depth, 1.0, atol=1e-6)


def test_coverage_matches_projection_of_the_edges():
    """A 0.5 m square at 1 m spans |u - cx| < 16 px: columns 16..47 and rows 8..39."""
    v, f = square(0.25)
    depth = render_depth(v, f, make_transform(np.eye(3), [0, 0, 1.0]), K, W, H)
    expected = np.zeros((H, W), bool)
    expected[8:40, 16:48] = True
    np.testing.assert_array_equal(depth > 0, expected)
    np.testing.assert_allclose(depth[expected], 1.0, atol=1e-6)
    assert np.all(depth[~expected] == 0)


def test_convention_image_axes_x_right_y_down():
    """Moving the object +x in the camera moves it right (columns); +y moves it down (rows)."""
    v, f = square(0.05)
    depth = render_depth(v, f, make_transform(np.eye(3), [0.2, 0.1, 1.0]), K, W, H)
    rows, cols = np.nonzero(depth)
    assert cols.mean() == pytest.approx(31.5 + 64 * 0.2, abs=0.6)
    assert rows.mean() == pytest.approx(23.5 + 64 * 0.1, abs=0.6)


def test_tilted_plane_depth_is_analytic():
    """Each pixel's depth is the ray-plane intersection z = (n . t) / (n . K^-1 [u, v, 1])."""
    v, f = square(50.0)
    R = axis_angle_to_matrix([0, 1, 0], np.deg2rad(30))
    t = np.array([0.0, 0.0, 1.0])
    depth = render_depth(v, f, make_transform(R, t), K, W, H)
    vv, uu = np.mgrid[0:H, 0:W]
    rays = np.stack([(uu - K[0, 2]) / K[0, 0], (vv - K[1, 2]) / K[1, 1], np.ones((H, W))], -1)
    n = R[:, 2]
    np.testing.assert_allclose(depth, (n @ t) / (rays @ n), rtol=1e-5)


def test_round_trip_backprojected_depth_lies_on_the_box_surface():
    mesh = centred_box()
    R = axis_angle_to_matrix([1.0, 2.0, 0.5], 0.7)
    T_cam_obj = make_transform(R, [0.01, -0.02, 0.4])
    depth = MeshDepthRenderer.from_mesh(mesh).render(T_cam_obj, K, W, H)
    points_cam, _ = backproject(depth, K)
    assert len(points_cam) > 50
    p = points_cam @ invert(T_cam_obj)[:3, :3].T + invert(T_cam_obj)[:3, 3]  # object frame
    half = np.array([0.05, 0.03, 0.02])
    # Inside the box (up to float32), and on at least one face.
    assert np.all(np.abs(p) <= half + 1e-5)
    assert np.all(np.min(np.abs(np.abs(p) - half), axis=1) < 1e-5)


def test_nothing_in_view_renders_zeros():
    v, f = square(0.1)
    behind = render_depth(v, f, make_transform(np.eye(3), [0, 0, -1.0]), K, W, H)
    aside = render_depth(v, f, make_transform(np.eye(3), [5.0, 0, 1.0]), K, W, H)
    assert not behind.any() and not aside.any()


def test_mesh_inputs_agree():
    mesh = centred_box()
    T = make_transform(axis_angle_to_matrix([0, 1, 1], 0.3), [0, 0, 0.5])
    ref = render_depth(*mesh_arrays(mesh), T, K, W, H)
    assert (ref > 0).sum() > 100
    for m in (mesh, o3d.t.geometry.TriangleMesh.from_legacy(mesh), mesh_arrays(mesh)):
        np.testing.assert_array_equal(MeshDepthRenderer.from_mesh(m).render(T, K, W, H), ref)
    renderer = MeshDepthRenderer.from_mesh(mesh)
    assert MeshDepthRenderer.from_mesh(renderer) is renderer


@pytest.mark.parametrize("vertices, triangles, match", [
    (np.zeros((4, 2)), [[0, 1, 2]], "vertices"),
    ([[0, 0, 0], [1, 0, 0], [np.nan, 1, 0]], [[0, 1, 2]], "vertices"),
    (np.eye(3), [[0, 1, 3]], "triangles"),
    (np.eye(3), [[0.0, 1.0, 2.0]], "triangles"),
    (np.eye(3), np.zeros((0, 3), int), "triangles"),
])
def test_bad_mesh_refused(vertices, triangles, match):
    with pytest.raises(InputError, match=match):
        MeshDepthRenderer(vertices, triangles)


def test_bad_render_arguments_refused():
    v, f = square(0.1)
    T = make_transform(np.eye(3), [0, 0, 1.0])
    with pytest.raises(InputError, match="T_cam_obj"):
        render_depth(v, f, T * 2.0, K, W, H)
    with pytest.raises(InputError, match="K"):
        render_depth(v, f, T, K * np.array([[-1], [1], [1]]), W, H)
    with pytest.raises(InputError, match="width"):
        render_depth(v, f, T, K, 0, H)
    with pytest.raises(InputError, match="height"):
        render_depth(v, f, T, K, W, 4.5)
    with pytest.raises(InputError, match="mesh"):
        MeshDepthRenderer.from_mesh("box.ply")
