"""Choosing among pose hypotheses made from several references (pipeline step 5).

``fused`` goes one step further with what the references already give: their points, all mapped
into the object frame by their known poses, form one cloud of the object's surface; it is
rendered through each hypothesis with a z-buffer, and the score is the silhouette IoU with the
query mask times the fraction of overlapping pixels whose rendered depth agrees with the query
depth (within 5 % of the diameter). It is also the estimator's confidence.

``miou`` is the paper's selector: every reference's object points are re-projected into the
query through a hypothesis, z-buffered, and compared with the query mask by IoU; the score of a
hypothesis is the mean IoU over all references. Query pixels where the observed depth is clearly
in front of the rendered surface are occluded in the query (by clutter): they are left out of
both the union and the intersection, so occlusion does not punish a correct pose.
"""

from __future__ import annotations

import math

import numpy as np

from coordar.errors import InputError
from coordar.geometry.camera import backproject
from coordar.geometry.transforms import invert, transform_points
from coordar.types import Hypothesis, RGBDView

SELECTORS = ("miou", "fused", "confidence", "miou+confidence", "oracle")


def render_point_depth(points_cam: np.ndarray, K: np.ndarray, shape: tuple[int, int],
                       splat_px: int = 1) -> np.ndarray:
    """Z-buffer of camera-frame points (N, 3): HxW float32 nearest depth, 0 where empty.

    Each point covers a square of ``2 * splat_px + 1`` pixels so that a surface sampled at a
    coarser resolution than the target image renders without holes.
    """
    H, W = shape
    zbuf = np.full(H * W, np.inf, np.float64)
    z = points_cam[:, 2]
    front = z > 1e-6
    pts, z = points_cam[front], z[front]
    u = np.round(K[0, 0] * pts[:, 0] / z + K[0, 2]).astype(np.int64)
    v = np.round(K[1, 1] * pts[:, 1] / z + K[1, 2]).astype(np.int64)
    for du in range(-splat_px, splat_px + 1):
        for dv in range(-splat_px, splat_px + 1):
            uu, vv = u + du, v + dv
            ok = (uu >= 0) & (uu < W) & (vv >= 0) & (vv < H)
            np.minimum.at(zbuf, vv[ok] * W + uu[ok], z[ok])
    zbuf[~np.isfinite(zbuf)] = 0.0
    return zbuf.reshape(H, W).astype(np.float32)


def reference_points_in_object(reference: RGBDView, max_points: int = 4000,
                               seed: int = 0) -> np.ndarray:
    """The reference's visible surface in the object frame, (N, 3) metres (subsampled)."""
    if reference.T_cam_obj is None:
        raise InputError("reference.T_cam_obj: a reference view needs its known object pose")
    points, _ = backproject(reference.depth, reference.K, reference.mask)
    if len(points) > max_points:
        points = points[np.random.default_rng(seed).choice(len(points), max_points, False)]
    return transform_points(invert(reference.T_cam_obj), points)


def _render_overlap(points_obj: np.ndarray, T_cam_obj: np.ndarray, query: RGBDView,
                    splat_px: int, occlusion_tol_m: float):
    """Rendered depth of the points in the query, and the intersection and union with its mask.

    Query pixels whose observed depth lies clearly in front of the rendering are hidden by
    something else in the query: they can neither support nor contradict the hypothesis.
    """
    rendered = render_point_depth(transform_points(T_cam_obj, points_obj), query.K,
                                  query.shape, splat_px)
    drawn = rendered > 0
    occluded = drawn & ~query.mask & (query.depth > 0) & (query.depth < rendered - occlusion_tol_m)
    return rendered, drawn & query.mask, (drawn | query.mask) & ~occluded


def reprojection_iou(points_obj: np.ndarray, T_cam_obj: np.ndarray, query: RGBDView,
                     splat_px: int, occlusion_tol_m: float) -> float:
    """IoU between the query mask and object points rendered through ``T_cam_obj``."""
    _, inter, union = _render_overlap(points_obj, T_cam_obj, query, splat_px, occlusion_tol_m)
    return float(inter.sum() / max(union.sum(), 1))


def splat_radius(reference: RGBDView, query: RGBDView) -> int:
    """Pixels a reference point must cover in the query: the ratio of the pixel footprints."""
    z_ref = float(np.median(reference.depth[reference.mask & (reference.depth > 0)]))
    z_q = float(np.median(query.depth[query.mask & (query.depth > 0)]))
    ratio = (query.K[0, 0] / z_q) / (reference.K[0, 0] / z_ref)
    return int(np.clip(math.ceil(ratio / 2.0), 1, 6))


def miou_scores(hypotheses: list[Hypothesis], query: RGBDView, references: list[RGBDView],
                occlusion_tol_m: float = 0.01) -> np.ndarray:
    """(H,) mean over references of the reprojected-mask IoU of each hypothesis."""
    clouds = [reference_points_in_object(r) for r in references]
    radii = [splat_radius(r, query) for r in references]
    scores = np.zeros(len(hypotheses))
    for h, hyp in enumerate(hypotheses):
        scores[h] = np.mean([reprojection_iou(c, hyp.T_cam_obj, query, s, occlusion_tol_m)
                             for c, s in zip(clouds, radii)])
    return scores


def fused_reference_cloud(references: list[RGBDView], max_points: int = 8000) -> np.ndarray:
    """(N, 3) object-frame points of every reference together (subsampled, seeded)."""
    cloud = np.concatenate([reference_points_in_object(r, max_points) for r in references])
    if len(cloud) > max_points:
        cloud = cloud[np.random.default_rng(0).choice(len(cloud), max_points, replace=False)]
    return cloud


def consistency_score(points_obj: np.ndarray, T_cam_obj: np.ndarray, query: RGBDView,
                      splat_px: int, depth_tol_m: float, occlusion_tol_m: float = 0.01
                      ) -> float:
    """Silhouette IoU x depth agreement of object points rendered through ``T_cam_obj``."""
    rendered, inter, union = _render_overlap(points_obj, T_cam_obj, query, splat_px,
                                             occlusion_tol_m)
    iou = inter.sum() / max(union.sum(), 1)
    both = inter & (query.depth > 0)
    agree = (np.abs(rendered[both] - query.depth[both]) < depth_tol_m).mean() if both.any() else 0.0
    return float(iou * agree)


def fused_scores(hypotheses: list[Hypothesis], query: RGBDView, references: list[RGBDView],
                 cloud: np.ndarray | None = None) -> np.ndarray:
    """(H,) :func:`consistency_score` of the fused reference cloud for each hypothesis.

    ``cloud``: the :func:`fused_reference_cloud` of ``references`` when the caller has it.
    """
    from coordar.geometry.roc import estimate_diameter

    cloud = fused_reference_cloud(references) if cloud is None else cloud
    splat = max(splat_radius(r, query) for r in references)
    tol = 0.05 * estimate_diameter(query.depth, query.mask, query.K)
    return np.array([consistency_score(cloud, h.T_cam_obj, query, splat, tol)
                     for h in hypotheses])


def confidence_scores(hypotheses: list[Hypothesis]) -> np.ndarray:
    """(H,) token confidence x inlier ratio (token confidence counts 1 when unavailable)."""
    return np.array([(1.0 if math.isnan(h.token_confidence) else h.token_confidence)
                     * h.inlier_ratio for h in hypotheses])


def oracle_scores(hypotheses: list[Hypothesis], T_cam_obj_gt: np.ndarray,
                  model_points: np.ndarray) -> np.ndarray:
    """(H,) minus the ADD error (m) against ground truth: evaluation only."""
    gt = transform_points(T_cam_obj_gt, model_points)
    return np.array([-np.linalg.norm(transform_points(h.T_cam_obj, model_points) - gt,
                                     axis=1).mean() for h in hypotheses])


def select(hypotheses: list[Hypothesis], query: RGBDView, references: list[RGBDView],
           selector: str = "miou", ground_truth: tuple[np.ndarray, np.ndarray] | None = None
           ) -> int:
    """Score every hypothesis in place (``Hypothesis.score``) and return the index of the best.

    Args:
        hypotheses: one per usable reference.
        query: the query view (full frame, its mask and depth).
        references: all reference views (posed).
        selector: one of ``SELECTORS``: ``miou`` (the paper's), ``fused``, ``confidence``
            (token confidence x inlier ratio), ``miou+confidence``, ``oracle``.
        ground_truth: ``(T_cam_obj_gt, model_points)``, required by ``oracle`` and refused by
            every other selector.
    """
    if selector not in SELECTORS:
        raise InputError(f"selector: unknown {selector!r}, choose one of {SELECTORS}")
    if not hypotheses:
        raise InputError("hypotheses: empty")
    if selector == "oracle":
        if ground_truth is None:
            raise InputError("selector 'oracle' needs ground_truth; it exists for evaluation only")
        scores = oracle_scores(hypotheses, *ground_truth)
    elif ground_truth is not None:
        raise InputError("ground_truth: only the 'oracle' selector may use ground truth")
    elif selector == "miou":
        scores = miou_scores(hypotheses, query, references)
    elif selector == "fused":
        scores = fused_scores(hypotheses, query, references)
    elif selector == "confidence":
        scores = confidence_scores(hypotheses)
    else:
        scores = miou_scores(hypotheses, query, references) * (
            0.5 + 0.5 * confidence_scores(hypotheses))
    for h, s in zip(hypotheses, scores):
        h.score = float(s)
    return int(np.argmax(scores))
