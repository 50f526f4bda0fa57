"""RANSAC around the Umeyama fit, with a metric inlier threshold relative to the diameter."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordar.errors import DegenerateGeometryError, InputError
from coordar.pose.umeyama import check_not_degenerate, kabsch_batched, umeyama
from coordar.validation import check_points, check_positive


@dataclass(frozen=True)
class RansacConfig:
    """RANSAC settings.

    Attributes:
        inlier_fraction: inlier threshold as a fraction of the object diameter.
        iterations: number of minimal (3-point) hypotheses, evaluated in one vectorised batch.
        refits: rounds of refitting on the inliers of the best hypothesis.
        score_points: correspondences (a seeded random subset) on which hypotheses are ranked.
        seed: seed of the sampling generator (same inputs + seed -> same answer).
    """

    inlier_fraction: float = 0.05
    iterations: int = 256
    refits: int = 3
    score_points: int = 1024
    seed: int = 0


@dataclass(frozen=True)
class RansacResult:
    """``T_dst_src`` (4x4), inlier ratio in [0, 1], and the (N,) bool inlier mask."""

    T_dst_src: np.ndarray
    inlier_ratio: float
    inliers: np.ndarray


def squared_residuals(T_dst_src: np.ndarray, src: np.ndarray, dst: np.ndarray) -> np.ndarray:
    """``|R_b src_m + t_b - dst_m|^2`` (m^2) for every hypothesis b and point m, as an (M, B) array.

    Args:
        T_dst_src: (B, 4, 4) hypotheses.
        src, dst: (M, 3) corresponding points (metres).

    The square is expanded, ``|s|^2 + |d|^2 + |t|^2 - 2 d.Rs + 2 s.R^T t - 2 d.t``, so that all
    B hypotheses are scored by one (M, 15) x (15, B) product instead of materialising the
    (B, M, 3) transformed points. The points are centred first (the residual is invariant to a
    common shift of src and of dst once t absorbs it), which keeps the cancellation in float64
    far below any inlier threshold.
    """
    src_mean, dst_mean = src.mean(axis=0), dst.mean(axis=0)
    s, d = src - src_mean, dst - dst_mean  # (M, 3)
    R = T_dst_src[:, :3, :3]  # (B, 3, 3)
    t = T_dst_src[:, :3, 3] + np.einsum("bij,j->bi", R, src_mean) - dst_mean  # (B, 3) centred
    point_terms = np.concatenate([
        -2.0 * (d[:, :, None] * s[:, None, :]).reshape(len(s), 9),  # pairs with vec(R)
        2.0 * s,  # pairs with R^T t
        -2.0 * d,  # pairs with t
    ], axis=1)  # (M, 15)
    hypothesis_terms = np.concatenate([
        R.reshape(len(R), 9), np.einsum("bji,bj->bi", R, t), t], axis=1)  # (B, 15)
    # einsum, not a BLAS matmul: OpenBLAS would start its own threads, which keep spinning
    # after the call and take the cores from the next network pass (estimate() 60 -> 140 ms)
    sq = np.einsum("mk,bk->mb", point_terms, hypothesis_terms)  # (M, B)
    sq += ((s ** 2).sum(axis=1) + (d ** 2).sum(axis=1))[:, None] + (t ** 2).sum(axis=1)[None]
    return np.maximum(sq, 0.0)


def ransac_rigid(src: np.ndarray, dst: np.ndarray, diameter: float,
                 config: RansacConfig = RansacConfig(),
                 weights: np.ndarray | None = None) -> RansacResult:
    """Robust rigid fit ``dst ~ R src + t`` from putative correspondences with outliers.

    Args:
        src, dst: (N, 3) corresponding points (metres).
        diameter: object diameter (metres); threshold = ``config.inlier_fraction * diameter``.
        config: RANSAC settings.
        weights: optional (N,) non-negative weights, used for sampling and the refit.

    Raises:
        InputError, DegenerateGeometryError: as :func:`coordar.pose.umeyama.umeyama`.
    """
    src = check_points(src, "src", min_count=0)
    dst = check_points(dst, "dst", min_count=0)
    if src.shape != dst.shape:
        raise InputError(f"src and dst: shapes differ, {src.shape} vs {dst.shape}")
    diameter = check_positive(diameter, "diameter")
    check_not_degenerate(src, "src")
    check_not_degenerate(dst, "dst")
    n = len(src)
    if weights is None:
        weights = np.ones(n)
    weights = np.asarray(weights, dtype=np.float64)
    if weights.shape != (n,) or np.any(~np.isfinite(weights)) or np.any(weights < 0):
        raise InputError(f"weights: expected ({n},) finite non-negative values")
    threshold = config.inlier_fraction * diameter
    rng = np.random.default_rng(config.seed)

    p = weights / weights.sum() if weights.sum() > 0 else None
    # minimal samples drawn with replacement in one call; the rare sample with a repeated index
    # is degenerate, gives a poor hypothesis and simply loses the vote
    samples = rng.choice(n, size=(config.iterations, 3), replace=True, p=p)  # (B, 3)
    T = kabsch_batched(src[samples], dst[samples])  # (B, 4, 4)
    # score the hypotheses on a fixed random subset: the ranking needs only a sample of the
    # correspondences, and the refit below uses all of them
    score_idx = rng.choice(n, size=min(n, config.score_points), replace=False)
    sq_residual = squared_residuals(T, src[score_idx], dst[score_idx])  # (M, B)
    scores = weights[score_idx] @ (sq_residual < threshold ** 2)  # (B,)
    T_best = T[int(np.argmax(scores))]
    inliers = np.linalg.norm(src @ T_best[:3, :3].T + T_best[:3, 3] - dst, axis=1) < threshold
    for _ in range(config.refits):
        if inliers.sum() < 3:
            break
        try:
            T_new = umeyama(src[inliers], dst[inliers], weights[inliers])
        except DegenerateGeometryError:
            break
        residual_new = np.linalg.norm(src @ T_new[:3, :3].T + T_new[:3, 3] - dst, axis=1)
        inliers_new = residual_new < threshold
        if inliers_new.sum() < inliers.sum():
            break
        T_best, inliers = T_new, inliers_new
    return RansacResult(T_dst_src=T_best, inlier_ratio=float(inliers.mean()), inliers=inliers)
