"""Pose from a predicted query ROC map (pipeline step 4).

The predicted ROC at a query pixel names the surface point, in the reference camera, that the
pixel sees. ``S^-1`` turns it into reference-camera metres; the query depth back-projected at the
same pixel gives the query-camera point. A robust rigid fit of those correspondences is
``T_ref_query``, and the query pose follows as ``T_query_obj = inv(T_ref_query) @ T_ref_obj``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordar.errors import DegenerateGeometryError, EstimationError
from coordar.geometry.camera import depth_to_xyz_map
from coordar.geometry.roc import RocFrame
from coordar.geometry.transforms import invert
from coordar.pose.ransac import RansacConfig, ransac_rigid

#: Fewest correspondences from which a pose is attempted.
MIN_CORRESPONDENCES = 12


@dataclass(frozen=True)
class RocSolution:
    """``T_query_obj`` (4x4), ``T_ref_query`` (4x4), RANSAC inlier ratio and correspondence count."""

    T_query_obj: np.ndarray
    T_ref_query: np.ndarray
    inlier_ratio: float
    n_correspondences: int


def correspondences_from_roc(
    roc: np.ndarray, valid: np.ndarray, query_depth: np.ndarray, query_K: np.ndarray,
    frame: RocFrame,
) -> tuple[np.ndarray, np.ndarray]:
    """Query-camera points (N, 3) and their reference-camera partners (N, 3), metres.

    Args:
        roc: RxRx3 predicted ROC map (normalised reference coordinates).
        valid: RxR bool, pixels where the prediction is used (predicted mask & query mask).
        query_depth: RxR query crop depth (m). query_K: 3x3 crop intrinsics.
        frame: the reference normalisation ``S``.
    """
    use = valid & (query_depth > 0)
    points_query = depth_to_xyz_map(query_depth, query_K)[use]
    points_ref = frame.from_roc(roc[use])
    return points_query, points_ref


def solve_pose_from_roc(
    roc: np.ndarray, valid: np.ndarray, query_depth: np.ndarray, query_K: np.ndarray,
    frame: RocFrame, T_ref_obj: np.ndarray, weights: np.ndarray | None = None,
    ransac: RansacConfig = RansacConfig(),
) -> RocSolution:
    """RANSAC-Umeyama pose from a ROC map.

    Args:
        roc, valid, query_depth, query_K, frame: as :func:`correspondences_from_roc`.
        T_ref_obj: 4x4 known object pose in the reference camera.
        weights: optional RxR per-pixel confidence used by RANSAC sampling and the refit.
        ransac: RANSAC settings; the threshold is relative to ``frame.diameter``.

    Raises:
        EstimationError: too few or degenerate correspondences.
    """
    points_query, points_ref = correspondences_from_roc(roc, valid, query_depth, query_K, frame)
    n = len(points_query)
    if n < MIN_CORRESPONDENCES:
        raise EstimationError(f"only {n} ROC correspondences (need {MIN_CORRESPONDENCES})")
    w = None
    if weights is not None:
        w = np.asarray(weights, dtype=np.float64)[valid & (query_depth > 0)] + 1e-6
    try:
        result = ransac_rigid(points_query, points_ref, frame.diameter, ransac, weights=w)
    except DegenerateGeometryError as exc:
        raise EstimationError(f"degenerate ROC correspondences: {exc}") from exc
    T_ref_query = result.T_dst_src
    return RocSolution(T_query_obj=invert(T_ref_query) @ T_ref_obj, T_ref_query=T_ref_query,
                       inlier_ratio=result.inlier_ratio, n_correspondences=n)
