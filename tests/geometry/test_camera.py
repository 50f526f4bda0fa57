import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.camera import backproject, depth_to_xyz_map, intrinsics_from_fov, project

K = np.array([[100.0, 0, 31.5], [0, 110.0, 23.5], [0, 0, 1]])


def test_backproject_project_round_trip_exact():
    rng = np.random.default_rng(0)
    depth = rng.uniform(0.3, 2.0, size=(48, 64)).astype(np.float32)
    depth[::7, ::5] = 0.0
    mask = np.zeros_like(depth, dtype=bool)
    mask[5:40, 10:50] = True
    points, pixels = backproject(depth, K, mask)
    assert points.shape[1] == 3 and len(points) == int((mask & (depth > 0)).sum())
    uv, z = project(points, K)
    np.testing.assert_allclose(uv, pixels, atol=1e-9)
    np.testing.assert_allclose(z, depth[pixels[:, 1], pixels[:, 0]], atol=1e-6)
    # the valid pixels' points of the whole-image map, exactly, in row-major order
    valid = mask & (depth > 0)
    np.testing.assert_array_equal(points, depth_to_xyz_map(depth, K)[valid])
    np.testing.assert_array_equal(pixels[:, ::-1], np.argwhere(valid))


def test_project_backproject_round_trip_from_points():
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-0.2, 0.2, 50), rng.uniform(-0.2, 0.2, 50),
                              rng.uniform(0.5, 1.5, 50)])
    uv, z = project(points, K)
    x = (uv[:, 0] - K[0, 2]) * z / K[0, 0]
    y = (uv[:, 1] - K[1, 2]) * z / K[1, 1]
    np.testing.assert_allclose(np.column_stack([x, y, z]), points, atol=1e-12)


def test_convention_principal_point_pixel_is_on_axis():
    depth = np.ones((48, 64), dtype=np.float32)
    xyz = depth_to_xyz_map(depth, np.array([[100.0, 0, 32], [0, 100.0, 24], [0, 0, 1]]))
    np.testing.assert_allclose(xyz[24, 32], [0, 0, 1])
    assert xyz[24, 40, 0] > 0 and xyz[30, 32, 1] > 0  # x right, y down


def test_points_behind_camera_project_to_nan():
    uv, _ = project(np.array([[0.0, 0.0, -1.0]]), K)
    assert np.isnan(uv).all()


def test_intrinsics_from_fov():
    K2 = intrinsics_from_fov(640, 480, 60.0)
    assert K2[1, 1] == pytest.approx(480 / (2 * np.tan(np.deg2rad(30))))
    assert K2[0, 0] == K2[1, 1]


def test_bad_inputs():
    with pytest.raises(InputError, match="millimetres"):
        backproject(np.full((8, 8), 800.0, np.float32), K)
    with pytest.raises(InputError, match="focal"):
        backproject(np.ones((8, 8), np.float32), np.diag([0.0, 1.0, 1.0]))
    with pytest.raises(InputError, match="NaN"):
        backproject(np.full((8, 8), np.nan, np.float32), K)
    with pytest.raises(InputError, match="mask"):
        backproject(np.ones((8, 8), np.float32), K, np.ones((4, 4), bool))


def test_normal_map_of_planes_faces_the_camera():
    from coordar.geometry.camera import normal_map

    K = np.array([[100.0, 0, 31.5], [0, 100.0, 23.5], [0, 0, 1]])
    wall = np.full((48, 64), 0.8, np.float32)
    n = normal_map(wall, K, window_px=5)
    np.testing.assert_allclose(n[5:-5, 5:-5], np.broadcast_to([0, 0, -1.0], (38, 54, 3)),
                               atol=1e-9)
    # a plane through (0, 0, 1) with unit normal n0: z = (n0 . p0) / (n0 . ray)
    n0 = np.array([0.3, -0.4, -1.0])
    n0 /= np.linalg.norm(n0)
    v, u = np.mgrid[0:48, 0:64].astype(np.float64)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    depth = (n0 @ [0, 0, 1.0]) / (rays @ n0)
    mask = np.zeros(depth.shape, bool)
    mask[10:40, 8:60] = True
    n = normal_map(depth.astype(np.float64), K, mask, window_px=3)
    inner = np.zeros_like(mask)
    inner[12:38, 10:58] = True
    np.testing.assert_allclose(n[inner], np.broadcast_to(n0, (inner.sum(), 3)), atol=1e-5)
    # the edge of the mask is averaged inside it only: still the plane's normal
    assert np.degrees(np.arccos(np.clip(n[mask] @ n0, -1, 1))).max() < 1.0
    assert not n[~mask].any()


def test_normal_map_refuses_bad_inputs():
    from coordar.geometry.camera import normal_map

    K = np.array([[100.0, 0, 7.5], [0, 100.0, 5.5], [0, 0, 1]])
    depth = np.ones((12, 16), np.float32)
    with pytest.raises(InputError, match="window_px"):
        normal_map(depth, K, window_px=0)
    with pytest.raises(InputError, match="mask"):
        normal_map(depth, K, np.ones((4, 4), bool))
