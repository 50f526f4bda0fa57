"""Pinhole camera: back-projection Pi^-1 and projection Pi, OpenCV convention.

Pixel ``(u, v)`` has its centre at integer coordinates, ``u`` along columns (x right) and ``v``
along rows (y down); the camera looks along +z. Depth is z-depth in metres, 0 = invalid.
"""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError
from coordar.validation import check_depth, check_intrinsics, check_points


def pixel_grid(height: int, width: int) -> tuple[np.ndarray, np.ndarray]:
    """Integer pixel coordinates ``(u, v)``, each HxW float64."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    return u, v


def depth_to_xyz_map(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Back-project every pixel: HxW depth (m) -> HxWx3 camera-frame points (m), 0 where invalid."""
    depth = check_depth(depth, require_valid=False)
    K = check_intrinsics(K)
    u, v = pixel_grid(*depth.shape)
    z = depth.astype(np.float64)
    x = (u - K[0, 2]) * z / K[0, 0]
    y = (v - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z], axis=-1)


def backproject(
    depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None
) -> tuple[np.ndarray, np.ndarray]:
    """Pi^-1: the camera-frame points of the valid pixels inside ``mask``.

    Args:
        depth: HxW z-depth in metres, 0 = invalid.
        K: 3x3 intrinsics in pixels.
        mask: optional HxW bool; pixels outside it are skipped.

    Returns:
        points: (N, 3) float64 metres in the camera frame.
        pixels: (N, 2) int64 ``(u, v)`` pixel coordinates of those points (row-major order).
    """
    depth = check_depth(depth, require_valid=False)
    valid = depth > 0
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != depth.shape:
            raise InputError(f"mask: shape {mask.shape} does not match depth shape {depth.shape}")
        valid &= mask
    v, u = np.nonzero(valid)
    xyz = depth_to_xyz_map(depth, K)
    return xyz[v, u], np.stack([u, v], axis=1).astype(np.int64)


def project(points: np.ndarray, K: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Pi: camera-frame points (N, 3) metres -> pixel coordinates (N, 2) float64 and depths (N,).

    Points with z <= 0 get NaN pixel coordinates.
    """
    points = check_points(points, "points", min_count=0)
    K = check_intrinsics(K)
    z = points[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u = K[0, 0] * points[:, 0] / z + K[0, 2]
        v = K[1, 1] * points[:, 1] / z + K[1, 2]
    uv = np.stack([u, v], axis=1)
    uv[z <= 0] = np.nan
    return uv, z


def intrinsics_from_fov(width: int, height: int, fov_y_deg: float) -> np.ndarray:
    """Square-pixel intrinsics from the vertical field of view; principal point at the centre.

    Renderers differ by half a pixel in their principal point; sim_scenes measures its own.
    """
    fy = height / (2.0 * np.tan(np.deg2rad(fov_y_deg) / 2.0))
    return np.array([[fy, 0.0, (width - 1) / 2.0], [0.0, fy, (height - 1) / 2.0], [0.0, 0.0, 1.0]])
