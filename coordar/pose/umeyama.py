"""Weighted Umeyama / Kabsch rigid fit without scale.

Finds ``T_dst_src`` minimising ``sum_i w_i || R src_i + t - dst_i ||^2`` (Umeyama 1991 with the
scale fixed to 1). The determinant correction keeps ``R`` a proper rotation (reflection-safe).
"""

from __future__ import annotations

import numpy as np

from coordar.errors import DegenerateGeometryError, InputError
from coordar.validation import check_points

#: Below this ratio of the second to the first singular value of the centred point spread the
#: points are treated as collinear (rotation about their line is undetermined).
COLLINEAR_RATIO = 1e-6


def kabsch_batched(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None
                   ) -> np.ndarray:
    """Unchecked batched core: (B, N, 3) src/dst (+ (B, N) weights) -> (B, 4, 4) ``T_dst_src``."""
    if weights is None:
        weights = np.ones(src.shape[:2])
    w = weights / np.maximum(weights.sum(axis=1, keepdims=True), 1e-300)  # (B, N)
    mu_src = np.einsum("bn,bnk->bk", w, src)  # (B, 3)
    mu_dst = np.einsum("bn,bnk->bk", w, dst)  # (B, 3)
    cov = np.einsum("bn,bni,bnj->bij", w, dst - mu_dst[:, None], src - mu_src[:, None])  # (B,3,3)
    U, _, Vt = np.linalg.svd(cov)
    d = np.sign(np.linalg.det(U @ Vt))  # (B,)
    D = np.tile(np.eye(3), (len(src), 1, 1))
    D[:, 2, 2] = np.where(d == 0, 1.0, d)
    R = U @ D @ Vt  # (B, 3, 3)
    t = mu_dst - np.einsum("bij,bj->bi", R, mu_src)
    T = np.tile(np.eye(4), (len(src), 1, 1))
    T[:, :3, :3] = R
    T[:, :3, 3] = t
    return T


def check_not_degenerate(points: np.ndarray, name: str, weights: np.ndarray | None = None
                         ) -> None:
    """Raise :class:`DegenerateGeometryError` unless ``points`` (N, 3) span at least a plane."""
    if len(points) < 3:
        raise DegenerateGeometryError(f"{name}: need at least 3 points, got {len(points)}")
    w = np.ones(len(points)) if weights is None else weights
    active = points[w > 0]
    if len(active) < 3:
        raise DegenerateGeometryError(
            f"{name}: need at least 3 points with positive weight, got {len(active)}")
    s = np.linalg.svd(active - active.mean(axis=0), compute_uv=False)
    if s[0] <= 1e-12 or s[1] / s[0] < COLLINEAR_RATIO:
        raise DegenerateGeometryError(f"{name}: points are collinear (or coincide)")


def umeyama(src: np.ndarray, dst: np.ndarray, weights: np.ndarray | None = None) -> np.ndarray:
    """Rigid transform ``T_dst_src`` (4x4) with ``dst ~ R src + t``.

    Args:
        src: (N, 3) points in frame src (metres).
        dst: (N, 3) corresponding points in frame dst (metres).
        weights: optional (N,) non-negative weights.

    Raises:
        InputError: mismatched shapes, non-finite values, negative weights.
        DegenerateGeometryError: fewer than 3 (positively weighted) points, or collinear points.
    """
    src = check_points(src, "src", min_count=0)
    dst = check_points(dst, "dst", min_count=0)
    if src.shape != dst.shape:
        raise InputError(f"src and dst: shapes differ, {src.shape} vs {dst.shape}")
    if weights is not None:
        weights = np.asarray(weights, dtype=np.float64)
        if weights.shape != (len(src),):
            raise InputError(f"weights: expected shape ({len(src)},), got {weights.shape}")
        if not np.all(np.isfinite(weights)) or np.any(weights < 0):
            raise InputError("weights: must be finite and non-negative")
    check_not_degenerate(src, "src", weights)
    check_not_degenerate(dst, "dst", weights)
    return kabsch_batched(src[None], dst[None], None if weights is None else weights[None])[0]
