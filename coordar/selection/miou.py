"""The paper's selector, ``miou``: every reference's object points re-projected into the query
through a hypothesis (z-buffered splats) and compared with the query mask by IoU; the score of
a hypothesis is the mean IoU over the references.

Query pixels where the observed depth is clearly in front of the rendered surface are occluded
in the query (by clutter): they are left out of the union, so occlusion does not punish a
correct pose.
"""

from __future__ import annotations

import numpy as np

from coordar.geometry.transforms import transform_points
from coordar.selection.config import SelectionConfig
from coordar.selection.render import render_point_depth, silhouette_overlap, splat_radius
from coordar.selection.surface import reference_surface
from coordar.types import Hypothesis, RGBDView


def reprojection_iou(points_obj: np.ndarray, T_cam_obj: np.ndarray, query: RGBDView,
                     splat_px: int, occlusion_tol_m: float) -> float:
    """IoU between the query mask and object points (N, 3, metres) rendered through
    ``T_cam_obj`` with ``splat_px`` splats (:func:`~coordar.selection.render.silhouette_overlap`
    for ``occlusion_tol_m``)."""
    rendered = render_point_depth(transform_points(T_cam_obj, points_obj), query.K, query.shape,
                                  splat_px)
    inter, union = silhouette_overlap(rendered, query, occlusion_tol_m)
    return float(inter.sum() / max(union.sum(), 1))


def miou_scores(hypotheses: list[Hypothesis], query: RGBDView, references: list[RGBDView],
                config: SelectionConfig = SelectionConfig()) -> np.ndarray:
    """(H,) mean over references of the reprojected-mask IoU of each hypothesis
    (``config.reference_points`` points per reference)."""
    clouds = [reference_surface(r, config.reference_points)[0] for r in references]
    radii = [splat_radius(r, query, config.max_splat_px) for r in references]
    scores = np.zeros(len(hypotheses))
    for h, hyp in enumerate(hypotheses):
        scores[h] = np.mean([reprojection_iou(c, hyp.T_cam_obj, query, s, config.occlusion_tol_m)
                             for c, s in zip(clouds, radii)])
    return scores
