"""Geometric consistency of a pose with the query: the fused reference cloud rendered through
it, silhouette IoU with the query mask times the fraction of overlapping pixels whose rendered
depth agrees with the query's observed depth.

One score, three uses: the ``fused`` selector, the gate that keeps an ICP refinement only when
it raises the score, and the estimate's confidence (``PoseEstimate.confidence``).
"""

from __future__ import annotations

import numpy as np

from coordar.geometry.roc import estimate_diameter
from coordar.geometry.transforms import transform_points
from coordar.selection.config import SelectionConfig
from coordar.selection.render import render_point_depth, silhouette_overlap, splat_radius
from coordar.selection.surface import fused_reference_cloud
from coordar.types import Hypothesis, RGBDView


def consistency_score(points_obj: np.ndarray, T_cam_obj: np.ndarray, query: RGBDView,
                      splat_px: int, depth_tol_m: float, occlusion_tol_m: float) -> float:
    """Silhouette IoU x depth agreement, in [0, 1], of object points rendered through
    ``T_cam_obj``.

    Args:
        points_obj: (N, 3) object-frame points, metres. T_cam_obj: 4x4 hypothesis.
        query: the query view. splat_px: half side of each point's square (pixels).
        depth_tol_m: an overlapping pixel agrees when rendered and observed depth differ by
            less than this (metres).
        occlusion_tol_m: as in :func:`~coordar.selection.render.silhouette_overlap`.
    """
    rendered = render_point_depth(transform_points(T_cam_obj, points_obj), query.K, query.shape,
                                  splat_px)
    inter, union = silhouette_overlap(rendered, query, occlusion_tol_m)
    iou = inter.sum() / max(union.sum(), 1)
    both = inter & (query.depth > 0)
    close = both & (np.abs(rendered - query.depth) < depth_tol_m)
    agree = close.sum() / both.sum() if both.any() else 0.0
    return float(iou * agree)


def fused_scores(hypotheses: list[Hypothesis], query: RGBDView, references: list[RGBDView],
                 cloud: np.ndarray | None = None, config: SelectionConfig = SelectionConfig(),
                 diameter: float | None = None) -> np.ndarray:
    """(H,) :func:`consistency_score` of the fused reference cloud with the query, per
    hypothesis, the depth tolerance ``config.depth_tol_d`` x the diameter estimated from the
    query.

    ``cloud``: the :func:`~coordar.selection.surface.fused_reference_cloud` of ``references``
    when the caller has it; ``diameter``: the query's estimated diameter (metres) when the
    caller has it.
    """
    cloud = fused_reference_cloud(references, config) if cloud is None else cloud
    splat = max(splat_radius(r, query, config.max_splat_px) for r in references)
    if diameter is None:
        diameter = estimate_diameter(query.depth, query.mask, query.K)
    tol = config.depth_tol_d * diameter
    return np.array([consistency_score(cloud, h.T_cam_obj, query, splat, tol,
                                       config.occlusion_tol_m)
                     for h in hypotheses])
