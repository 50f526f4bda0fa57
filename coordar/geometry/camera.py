"""Pinhole camera: back-projection Pi^-1 and projection Pi, OpenCV convention.

Pixel ``(u, v)`` has its centre at integer coordinates, ``u`` along columns (x right) and ``v``
along rows (y down); the camera looks along +z. Depth is z-depth in metres, 0 = invalid.
"""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError
from coordar.validation import check_depth, check_intrinsics, check_points


#: the camera frame after a quarter turn of its image (``np.rot90`` / ``torch.rot90``, k=1, over
#: the image's rows and columns) in the one before: ``p_new = ROLL_90 @ p_old`` (x' = y,
#: y' = -x), a roll of -90 degrees about the viewing direction
ROLL_90 = np.array([[0.0, 1.0, 0.0], [-1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])


def rolled_intrinsics(K, width: int):
    """The intrinsics of a camera whose image of ``width`` pixels was turned a quarter
    (:data:`ROLL_90`): a pixel ``(u, v)`` goes to ``(v, width - 1 - u)``, so
    ``K' = [[fy, 0, cy], [0, fx, width - 1 - cx], [0, 0, 1]]``, exactly (no resampling).

    Args:
        K: (..., 3, 3) pinhole intrinsics in pixels, a floating numpy array or torch tensor.
        width: W of the image before the turn.

    Returns:
        (..., 3, 3) of the same kind.
    """
    K2 = K * 0
    K2[..., 0, 0], K2[..., 0, 2] = K[..., 1, 1], K[..., 1, 2]
    K2[..., 1, 1], K2[..., 1, 2] = K[..., 0, 0], (width - 1) - K[..., 0, 2]
    K2[..., 2, 2] = 1.0
    return K2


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


def _valid_pixels(depth: np.ndarray, mask: np.ndarray | None
                  ) -> tuple[np.ndarray, np.ndarray]:
    """The checked depth and its HxW bool valid pixels (depth > 0, inside ``mask`` if given)."""
    depth = check_depth(depth, require_valid=False)
    valid = depth > 0
    if mask is not None:
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != depth.shape:
            raise InputError(f"mask: shape {mask.shape} does not match depth shape {depth.shape}")
        valid &= mask
    return depth, valid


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
    depth, valid = _valid_pixels(depth, mask)
    K = check_intrinsics(K)
    v, u = np.nonzero(valid)
    # only the valid pixels: the same arithmetic as depth_to_xyz_map, at a fraction of the cost
    z = depth[v, u].astype(np.float64)
    x = (u - K[0, 2]) * z / K[0, 0]
    y = (v - K[1, 2]) * z / K[1, 1]
    return np.stack([x, y, z], axis=1), np.stack([u, v], axis=1).astype(np.int64)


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


def normal_map(depth: np.ndarray, K: np.ndarray, mask: np.ndarray | None = None,
               window_px: int = 5) -> np.ndarray:
    """Unit surface normals of a depth image, facing the camera: HxW depth (m) -> HxWx3.

    The camera-frame points are first averaged over the valid pixels of a ``window_px`` square
    (a normalised convolution, so the edge of the valid region does not drag them towards the
    camera centre), which smooths sensor noise at the scale of the window; the normal is then
    the cross product of the averaged points' central differences along ``u`` and ``v``,
    turned to face the camera (``n . p < 0``).

    Args:
        depth: HxW z-depth in metres, 0 = invalid.
        K: 3x3 intrinsics in pixels.
        mask: optional HxW bool; only its valid pixels are used and given a normal.
        window_px: side of the averaging window in pixels (>= 1; 1 = no smoothing).

    Returns:
        HxWx3 float64 unit normals in the camera frame, 0 at invalid pixels or where the
        surface is degenerate (a single pixel, a depth step seen edge-on).
    """
    from scipy.ndimage import uniform_filter

    depth, valid = _valid_pixels(depth, mask)
    if int(window_px) < 1:
        raise InputError(f"window_px: must be >= 1, got {window_px}")
    w = int(window_px)
    # one contiguous HxW array per coordinate: twice as fast as HxWx3 with its short
    # last axis, and the same arithmetic in the same order
    xyz = depth_to_xyz_map(np.where(valid, depth, 0.0), K)
    weight = np.maximum(uniform_filter(valid.astype(np.float64), w, mode="constant"), 1e-12)
    smooth = [uniform_filter(np.ascontiguousarray(xyz[..., c]), w, mode="constant") / weight
              for c in range(3)]
    du = [np.gradient(c, axis=1) for c in smooth]
    dv = [np.gradient(c, axis=0) for c in smooth]
    normals = [du[1] * dv[2] - du[2] * dv[1], du[2] * dv[0] - du[0] * dv[2],
               du[0] * dv[1] - du[1] * dv[0]]
    length = np.sqrt(normals[0] * normals[0] + normals[1] * normals[1] + normals[2] * normals[2])
    ok = valid & (length > 1e-12)
    scale = np.maximum(length, 1e-12)
    normals = [np.where(ok, c / scale, 0.0) for c in normals]
    facing_away = sum(n * p for n, p in zip(normals, smooth)) > 0
    sign = np.where(facing_away, -1.0, 1.0)
    return np.stack([c * sign for c in normals], axis=-1)
