"""Input checks specific to the pose metrics (private; built on :mod:`coordar.validation`).

Metric functions take a pose as ``(R, t)``: ``R`` a 3x3 rotation and ``t`` a 3-vector in metres,
together mapping object-frame points into the camera frame (``p_cam = R @ p_obj + t``, i.e. the
blocks of ``T_cam_obj``).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np

from coordar.errors import InputError
from coordar.validation import (
    MILLIMETRE_DEPTH_MEDIAN_M, check_points, check_positive, check_transform,
)

#: An object whose model spans more than this many metres is almost surely given in millimetres.
MAX_OBJECT_SIZE_M = 10.0


def check_rotation(R: np.ndarray, name: str) -> np.ndarray:
    """Check a 3x3 proper rotation (orthonormal, det +1); returns float64."""
    R = np.asarray(R, dtype=np.float64)
    if R.shape != (3, 3):
        raise InputError(f"{name}: expected a 3x3 rotation matrix, got shape {R.shape}")
    T = np.eye(4)
    T[:3, :3] = R
    check_transform(T, name)
    return R


def check_translation(t: np.ndarray, name: str) -> np.ndarray:
    """Check a translation of shape (3,), (3, 1) or (1, 3) in metres; returns (3,) float64."""
    t = np.asarray(t, dtype=np.float64)
    if t.shape not in ((3,), (3, 1), (1, 3)):
        raise InputError(f"{name}: expected a translation of shape (3,), got shape {t.shape}")
    t = t.reshape(3)
    if not np.all(np.isfinite(t)):
        raise InputError(f"{name}: contains NaN or inf")
    return t


def check_pose(R: np.ndarray, t: np.ndarray, suffix: str) -> tuple[np.ndarray, np.ndarray]:
    """Check ``R_<suffix>`` and ``t_<suffix>``; a ground-truth ``t`` beyond 20 m reads as mm."""
    R = check_rotation(R, f"R_{suffix}")
    t = check_translation(t, f"t_{suffix}")
    if suffix == "gt" and np.linalg.norm(t) > MILLIMETRE_DEPTH_MEDIAN_M:
        raise InputError(
            f"t_gt: is {np.linalg.norm(t):.1f} from the camera; translations must be in metres, "
            "and this looks like millimetres (divide by 1000)"
        )
    return R, t


def check_model_points(points: np.ndarray, name: str = "model_points") -> np.ndarray:
    """Check (N, 3) object-frame model points in metres (N >= 1); returns float64."""
    points = check_points(points, name, min_count=1)
    size = float(np.linalg.norm(points.max(axis=0) - points.min(axis=0)))
    if size > MAX_OBJECT_SIZE_M:
        raise InputError(
            f"{name}: spans {size:.1f}; model points must be in metres, and this looks like "
            "millimetres (divide by 1000)"
        )
    return points


def check_diameter(diameter: float, name: str = "diameter") -> float:
    """Check an object diameter in metres: finite, positive and not millimetre-sized."""
    diameter = check_positive(diameter, name)
    if diameter > MAX_OBJECT_SIZE_M:
        raise InputError(
            f"{name}: is {diameter:.1f}; the diameter must be in metres, and this looks like "
            "millimetres (divide by 1000)"
        )
    return diameter


def check_symmetries(symmetries: Sequence[np.ndarray] | None) -> list[np.ndarray]:
    """Check a list of 4x4 object-frame symmetry transforms; ``None`` means identity only."""
    if symmetries is None:
        return [np.eye(4)]
    if isinstance(symmetries, np.ndarray) and symmetries.ndim == 2:
        raise InputError("symmetries: expected a sequence of 4x4 transforms, got one 2-D array")
    symmetries = list(symmetries)
    if not symmetries:
        raise InputError("symmetries: is empty; pass None for the identity only")
    return [check_transform(S, f"symmetries[{i}]") for i, S in enumerate(symmetries)]


def check_errors(errors: np.ndarray, name: str = "errors") -> np.ndarray:
    """Check per-sample errors (N,) or (N, K): non-empty, no NaN, non-negative (inf allowed)."""
    errors = np.asarray(errors, dtype=np.float64)
    if errors.ndim not in (1, 2) or errors.shape[0] == 0 or errors.size == 0:
        raise InputError(f"{name}: expected a non-empty (N,) or (N, K) array, got {errors.shape}")
    if np.any(np.isnan(errors)):
        raise InputError(f"{name}: contains NaN; give a missing estimate the error inf instead")
    if np.any(errors < 0):
        raise InputError(f"{name}: contains negative errors")
    return errors


def check_image_size(width: int, height: int, names: tuple[str, str] = ("width", "height")
                     ) -> tuple[int, int]:
    """Check positive integer image dimensions in pixels (error messages use ``names``)."""
    out = []
    for value, name in zip((width, height), names):
        numeric = isinstance(value, (int, np.integer, float, np.floating))
        ok = numeric and not isinstance(value, bool)
        if not ok or not np.isfinite(value) or int(value) != value or int(value) <= 0:
            raise InputError(f"{name}: must be a positive integer number of pixels, got {value!r}")
        out.append(int(value))
    return out[0], out[1]
