"""Input checks shared by every public function.

Each ``check_*`` returns the (possibly converted) array and raises :class:`InputError` naming the
argument when it is malformed. Keeping them in one place gives one wording for one problem.
"""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError

#: A valid median depth above this many metres means the map is almost surely in millimetres.
MILLIMETRE_DEPTH_MEDIAN_M = 20.0
#: Fewest mask pixels from which a view is usable (a 4x4 blob).
MIN_MASK_PIXELS = 16


def check_rgb(rgb: np.ndarray, name: str = "rgb") -> np.ndarray:
    """Check an HxWx3 uint8 colour image."""
    rgb = np.asarray(rgb)
    if rgb.ndim != 3 or rgb.shape[2] != 3:
        raise InputError(f"{name}: expected an HxWx3 image, got shape {rgb.shape}")
    if rgb.dtype != np.uint8:
        raise InputError(f"{name}: expected dtype uint8, got {rgb.dtype}")
    return rgb


def check_depth(depth: np.ndarray, name: str = "depth", require_valid: bool = True) -> np.ndarray:
    """Check an HxW depth map in metres (0 = invalid); returns it as float32.

    Raises:
        InputError: wrong shape, non-finite values, negative values, no valid pixel (when
            ``require_valid``), or a valid median above 20, which means millimetres.
    """
    depth = np.asarray(depth)
    if depth.ndim != 2:
        raise InputError(f"{name}: expected an HxW depth map, got shape {depth.shape}")
    if not np.issubdtype(depth.dtype, np.number):
        raise InputError(f"{name}: expected a numeric depth map, got dtype {depth.dtype}")
    depth = depth.astype(np.float32, copy=False)
    if not np.all(np.isfinite(depth)):
        raise InputError(f"{name}: contains NaN or inf; mark invalid pixels with 0 instead")
    if np.any(depth < 0):
        raise InputError(f"{name}: contains negative depth values")
    valid = depth > 0
    if require_valid and not valid.any():
        raise InputError(f"{name}: has no valid (non-zero) pixel")
    if valid.any():
        # every k-th valid depth: a median of thousands tells metres from millimetres as well
        # as one of the whole image, at a fraction of the cost of checking every view
        values = depth[valid]
        median = float(np.median(values[::max(1, len(values) // 4096)]))
        if median > MILLIMETRE_DEPTH_MEDIAN_M:
            raise InputError(
                f"{name}: valid median depth is {median:.1f}; depth must be in metres, and this "
                "looks like millimetres (divide by 1000)"
            )
    return depth


def check_mask(
    mask: np.ndarray, name: str = "mask", shape: tuple[int, int] | None = None,
    min_pixels: int = MIN_MASK_PIXELS,
) -> np.ndarray:
    """Check an HxW boolean mask with at least ``min_pixels`` set pixels; returns it as bool."""
    mask = np.asarray(mask)
    if mask.ndim != 2:
        raise InputError(f"{name}: expected an HxW mask, got shape {mask.shape}")
    if mask.dtype != bool:
        if not np.issubdtype(mask.dtype, np.integer) or not np.isin(mask, (0, 1)).all():
            raise InputError(f"{name}: expected a boolean (or 0/1) mask, got dtype {mask.dtype}")
        mask = mask.astype(bool)
    if shape is not None and mask.shape != tuple(shape):
        raise InputError(f"{name}: shape {mask.shape} does not match the image shape {tuple(shape)}")
    count = int(mask.sum())
    if count < min_pixels:
        raise InputError(f"{name}: has {count} pixels set, fewer than the {min_pixels} needed")
    return mask


def check_intrinsics(K: np.ndarray, name: str = "K") -> np.ndarray:
    """Check a 3x3 pinhole intrinsics matrix with positive focal lengths; returns float64."""
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise InputError(f"{name}: expected a 3x3 intrinsics matrix, got shape {K.shape}")
    if not np.all(np.isfinite(K)):
        raise InputError(f"{name}: contains NaN or inf")
    if K[0, 0] <= 0 or K[1, 1] <= 0:
        raise InputError(f"{name}: focal lengths must be positive, got fx={K[0, 0]}, fy={K[1, 1]}")
    if not np.allclose(K[2], [0.0, 0.0, 1.0]) or abs(K[1, 0]) > 1e-9:
        raise InputError(f"{name}: last row must be [0, 0, 1] and K[1, 0] must be 0")
    return K


def check_transform(T: np.ndarray, name: str = "T", atol: float = 1e-4) -> np.ndarray:
    """Check a 4x4 rigid transform (orthonormal rotation, det +1, last row [0 0 0 1]).

    Returns:
        The transform as float64.
    """
    T = np.asarray(T, dtype=np.float64)
    if T.shape != (4, 4):
        raise InputError(f"{name}: expected a 4x4 homogeneous transform, got shape {T.shape}")
    if not np.all(np.isfinite(T)):
        raise InputError(f"{name}: contains NaN or inf")
    if not np.allclose(T[3], [0.0, 0.0, 0.0, 1.0], atol=atol):
        raise InputError(f"{name}: last row must be [0, 0, 0, 1], got {T[3]}")
    R = T[:3, :3]
    if not np.allclose(R.T @ R, np.eye(3), atol=atol) or np.linalg.det(R) < 0:
        raise InputError(f"{name}: rotation block is not a proper rotation (non-rigid transform)")
    return T


def check_points(points: np.ndarray, name: str = "points", min_count: int = 1) -> np.ndarray:
    """Check an (N, 3) array of finite points; returns float64."""
    points = np.asarray(points, dtype=np.float64)
    if points.ndim != 2 or points.shape[1] != 3:
        raise InputError(f"{name}: expected shape (N, 3), got {points.shape}")
    if points.shape[0] < min_count:
        raise InputError(f"{name}: needs at least {min_count} points, got {points.shape[0]}")
    if not np.all(np.isfinite(points)):
        raise InputError(f"{name}: contains NaN or inf")
    return points


def check_positive(value: float, name: str) -> float:
    """Check a finite, strictly positive scalar."""
    value = float(value)
    if not np.isfinite(value) or value <= 0:
        raise InputError(f"{name}: must be a finite positive number, got {value}")
    return value
