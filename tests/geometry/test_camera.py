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
