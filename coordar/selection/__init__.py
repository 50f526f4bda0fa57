"""Choosing among pose hypotheses made from several references (pipeline step 5).

``fused`` goes one step further with what the references already give: their points, all mapped
into the object frame by their known poses, form one cloud of the object's surface; it is
rendered through each hypothesis with a z-buffer, and the score is the silhouette IoU with the
query mask times the fraction of overlapping pixels whose rendered depth agrees with the query
depth (within 5 % of the diameter). It is also the estimator's confidence.

``fused+color`` asks of a hypothesis only what the views can actually contradict, point by
point and without a z-buffer, because the references rarely show the whole object: the face it
rested on at the registration station is never seen, so the true pose of a query that sees that
face renders the far side of the fused surface and looks wrong to ``fused`` (development set,
8 references: the true pose scored below the chosen wrong one in 6 of 7 misses). Its terms, each
in [0, 1] and multiplied:

- free space in the query: the fraction of the fused points that are *not* in front of the
  query's observed depth at their pixel (the query camera looked past where the hypothesis puts
  surface; this also counts a silhouette that spills onto seen background). Points behind the
  observed depth are hidden (the far side, clutter) and contradict nothing;
- free space in the references: the fraction of the query's points, placed in the object frame
  by the hypothesis, that no reference saw past. A query point on a face no reference saw lies
  behind their surfaces, so it is not counted against the pose;
- the colours: where fused points land on the query's observed surface (within 5 % of the
  diameter), their colours in the references are correlated with the query's there, since on an
  object that looks alike in shape from two sides a hypothesis turned the wrong way round still
  puts the texture in the wrong place. Every view's shading is divided out of its colours
  first (``coordar.selection.shading``: each view has its own lights, and a raw correlation rewarded
  putting the references' bright faces on the query's bright faces). The term counts by how
  textured the references are (:func:`texture_weight`): on a texture-less object the
  correlation only measures what is left of the shading;
- the surface fit: the fraction of the query's points within 5 % of the diameter of the fused
  surface, the one term that rewards covering the query's surface. One reference shows one
  side of the object, so at a large rotation much of what the query sees is surface it never
  saw, and a tight fit would favour the poses that turn the query's surface onto the seen side
  (the network's own failure); with one reference it counts within 10 % of the diameter
  (development sets, one reference: 5 % 78.5, no fit 80.0, 10 % 80.8 ADD(-S), ADD-S 98.1 / 97.3
  / 98.8).

``miou`` is the paper's selector: every reference's object points are re-projected into the
query through a hypothesis, z-buffered, and compared with the query mask by IoU; the score of a
hypothesis is the mean IoU over all references. Query pixels where the observed depth is clearly
in front of the rendered surface are occluded in the query (by clutter): they are left out of
both the union and the intersection, so occlusion does not punish a correct pose.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import minimum_filter
from scipy.spatial import cKDTree

from coordar.errors import InputError
from coordar.geometry.camera import backproject, project
from coordar.geometry.transforms import invert, transform_points
from coordar.selection.shading import shading_free_rgb
from coordar.types import Hypothesis, RGBDView

SELECTORS = ("miou", "fused", "fused+color", "confidence", "miou+confidence")


def render_point_depth(points_cam: np.ndarray, K: np.ndarray, shape: tuple[int, int],
                       splat_px: int = 1) -> np.ndarray:
    """Z-buffer of camera-frame points (N, 3): HxW float32 nearest depth, 0 where empty.

    Each point covers a square of ``2 * splat_px + 1`` pixels so that a surface sampled at a
    coarser resolution than the target image renders without holes.
    """
    return render_points(points_cam, K, shape, splat_px)[0]


def render_points(points_cam: np.ndarray, K: np.ndarray, shape: tuple[int, int],
                  splat_px: int = 1, colors: np.ndarray | None = None
                  ) -> tuple[np.ndarray, np.ndarray | None]:
    """Z-buffer of camera-frame points (N, 3), and optionally their colours.

    Args:
        points_cam: (N, 3) metres in the camera frame. K: 3x3 intrinsics. shape: (H, W).
        splat_px: each point covers ``2 * splat_px + 1`` pixels square.
        colors: (N, 3) float colours of the points, or None.

    Returns:
        depth: HxW float32 nearest depth in metres, 0 where empty.
        image: HxWx3 float32 colour of the nearest point (0 where empty), None without colors.
    """
    # Each point is drawn as one pixel holding its depth rank; a minimum filter of the splat's
    # size then gives every pixel the nearest point whose square covers it (the same as drawing
    # every square, at a fraction of the cost), all on the canvas the points can reach.
    H, W = shape
    depth = np.zeros((H, W), np.float32)
    image = None if colors is None else np.zeros((H, W, 3), np.float32)
    s = int(splat_px)
    z = points_cam[:, 2]
    idx = np.nonzero(z > 1e-6)[0]
    z = z[idx]
    u = np.round(K[0, 0] * points_cam[idx, 0] / z + K[0, 2]).astype(np.int64)
    v = np.round(K[1, 1] * points_cam[idx, 1] / z + K[1, 2]).astype(np.int64)
    near = (u >= -s) & (u < W + s) & (v >= -s) & (v < H + s)
    if not near.any():
        return depth, image
    idx, z, u, v = idx[near], z[near], u[near], v[near]
    order = np.argsort(z, kind="stable")  # rank r is the r-th nearest point
    rank = np.empty(len(z), np.int64)
    rank[order] = np.arange(len(z))
    u0, v0 = int(u.min()) - s, int(v.min()) - s
    cw, ch = int(u.max()) + s - u0 + 1, int(v.max()) + s - v0 + 1
    empty = len(z)
    canvas = np.full(ch * cw, empty, np.int64)
    np.minimum.at(canvas, (v - v0) * cw + (u - u0), rank)
    canvas = canvas.reshape(ch, cw)
    if s > 0:
        canvas = minimum_filter(canvas, size=2 * s + 1, mode="constant", cval=empty)
    x0, y0, x1, y1 = max(u0, 0), max(v0, 0), min(u0 + cw, W), min(v0 + ch, H)
    if x0 >= x1 or y0 >= y1:
        return depth, image
    window = canvas[y0 - v0:y1 - v0, x0 - u0:x1 - u0]
    hit = window < empty
    winner = order[window[hit]]  # the nearest point at each covered pixel
    depth[y0:y1, x0:x1][hit] = z[winner]
    if image is not None:
        image[y0:y1, x0:x1][hit] = np.asarray(colors, np.float32)[idx[winner]]
    return depth, image


def reference_surface(reference: RGBDView, max_points: int | None = 4000, seed: int = 0,
                      shading_free: bool = False) -> tuple[np.ndarray, np.ndarray]:
    """The reference's visible surface in the object frame, subsampled (seeded; None = every
    valid pixel).

    Args:
        shading_free: the colours with the view's shading divided out
            (:func:`coordar.selection.shading.shading_free_rgb`) instead of its RGB; the points are the
            same either way.

    Returns:
        points: (N, 3) metres in the object frame.
        colors: (N, 3) float32 RGB in [0, 1] of those points in the reference image (shading
        free: about 1 where the albedo is the object's mean, unbounded).
    """
    if reference.T_cam_obj is None:
        raise InputError("reference.T_cam_obj: a reference view needs its known object pose")
    points, pixels = backproject(reference.depth, reference.K, reference.mask)
    if shading_free:
        colors = shading_free_rgb(reference)[pixels[:, 1], pixels[:, 0]].astype(np.float32)
    else:
        colors = reference.rgb[pixels[:, 1], pixels[:, 0]].astype(np.float32) / 255.0
    if max_points is not None and len(points) > max_points:
        keep = np.random.default_rng(seed).choice(len(points), max_points, False)
        points, colors = points[keep], colors[keep]
    return transform_points(invert(reference.T_cam_obj), points), colors


def query_points(query: RGBDView, max_points: int, seed: int = 0) -> np.ndarray:
    """The query's object points (N, 3) in its camera frame, metres: every masked pixel with
    depth, subsampled to ``max_points`` (seeded) when there are more."""
    points, _ = backproject(query.depth, query.K, query.mask)
    if len(points) > max_points:
        points = points[np.random.default_rng(seed).choice(len(points), max_points, False)]
    return points


def reference_points_in_object(reference: RGBDView, max_points: int = 4000,
                               seed: int = 0) -> np.ndarray:
    """The reference's visible surface in the object frame, (N, 3) metres (subsampled)."""
    return reference_surface(reference, max_points, seed)[0]


def _overlap(rendered: np.ndarray, query: RGBDView, occlusion_tol_m: float):
    """Intersection and union (HxW bool) of a rendered depth's silhouette with the query mask.

    Query pixels whose observed depth lies clearly in front of the rendering are hidden by
    something else in the query: they can neither support nor contradict the hypothesis.
    """
    drawn = rendered > 0
    occluded = drawn & ~query.mask & (query.depth > 0) & (query.depth < rendered - occlusion_tol_m)
    return drawn & query.mask, (drawn | query.mask) & ~occluded


def reprojection_iou(points_obj: np.ndarray, T_cam_obj: np.ndarray, query: RGBDView,
                     splat_px: int, occlusion_tol_m: float) -> float:
    """IoU between the query mask and object points rendered through ``T_cam_obj``."""
    rendered = render_point_depth(transform_points(T_cam_obj, points_obj), query.K, query.shape,
                                  splat_px)
    inter, union = _overlap(rendered, query, occlusion_tol_m)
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


def fused_reference_surface(references: list[RGBDView], max_points: int = 8000,
                            shading_free: bool = True) -> tuple[np.ndarray, np.ndarray]:
    """Object-frame points (N, 3) of every reference together (subsampled, seeded) and their
    colours (N, 3): each view's shading divided out by default, as the colour term of
    ``fused+color`` compares them (``shading_free`` as in :func:`reference_surface`; the same
    points either way)."""
    parts = [reference_surface(r, max_points, shading_free=shading_free) for r in references]
    cloud = np.concatenate([p for p, _ in parts])
    colors = np.concatenate([c for _, c in parts])
    if len(cloud) > max_points:
        keep = np.random.default_rng(0).choice(len(cloud), max_points, replace=False)
        cloud, colors = cloud[keep], colors[keep]
    return cloud, colors


def fused_reference_cloud(references: list[RGBDView], max_points: int = 8000) -> np.ndarray:
    """(N, 3) object-frame points of every reference together (subsampled, seeded)."""
    return fused_reference_surface(references, max_points, shading_free=False)[0]


def color_agreement(colors_a: np.ndarray, colors_b: np.ndarray, min_count: int = 30) -> float:
    """How well two sets of colours match, pair by pair: (1 + NCC) / 2 in [0, 1].

    NCC is the normalised cross-correlation per channel (mean over R, G, B): it ignores a gain
    and an offset per channel, so the different lighting of reference and query views matters
    less than where the texture lands (and either set may be in [0, 1] or 0-255). Fewer than
    ``min_count`` pairs give the neutral 0.5.

    Args:
        colors_a, colors_b: (M, 3) colours (float or uint8), row i of one paired with row i of
            the other.
    """
    if len(colors_a) != len(colors_b):
        raise InputError(f"colors: {len(colors_a)} and {len(colors_b)} rows do not pair up")
    if len(colors_a) < min_count:
        return 0.5
    a = np.asarray(colors_a, np.float64) - np.mean(colors_a, axis=0)
    b = np.asarray(colors_b, np.float64) - np.mean(colors_b, axis=0)
    ncc = (a * b).sum(axis=0) / np.sqrt((a * a).sum(axis=0) * (b * b).sum(axis=0) + 1e-12)
    return float((1.0 + ncc.mean()) / 2.0)


def texture_weight(colors: np.ndarray, chroma_floor: float = 0.004) -> float:
    """How much the colour term may count, in [0, 1]: ``s^2 / (s^2 + chroma_floor^2)``.

    ``s`` is the standard deviation of the chromaticity ``(r, g) / (r + g + b)`` of the
    references' surface colours (mean over the two channels), which shading does not change: a
    texture-less object under one light has ``s`` near 0 (under 0.0025 on every texture-less
    development object) and gets a weight near 0, a textured one (``s`` above 0.006) a weight
    near 1.

    Args:
        colors: (N, 3) float RGB of the references' points, in [0, 1] or shading-free (a
            common factor per point leaves the chromaticity as it is).
    """
    colors = np.asarray(colors, np.float64)
    if len(colors) < 2:
        return 0.0
    chroma = colors[:, :2] / (colors.sum(axis=1, keepdims=True) + 1e-3)
    s2 = float(chroma.std(axis=0).mean()) ** 2
    return s2 / (s2 + chroma_floor ** 2)


def surface_fit(surface_tree: cKDTree, T_cam_obj: np.ndarray, query_points_cam: np.ndarray,
                tol_m: float) -> float:
    """Fraction of the query's points within ``tol_m`` of the object surface placed by a pose.

    Args:
        surface_tree: KD-tree of the object-frame surface points (metres).
        T_cam_obj: 4x4 pose hypothesis of the object in the query camera.
        query_points_cam: (M, 3) the query's object points in its camera frame, metres.
        tol_m: distance in metres under which a query point counts as on the surface.
    """
    if len(query_points_cam) == 0:
        return 0.0
    distance, _ = surface_tree.query(transform_points(invert(T_cam_obj), query_points_cam),
                                     workers=-1)
    return float(np.mean(distance < tol_m))


def consistency_score(points_obj: np.ndarray, T_cam_obj: np.ndarray, query: RGBDView,
                      splat_px: int, depth_tol_m: float, occlusion_tol_m: float = 0.01) -> float:
    """Silhouette IoU x depth agreement of object points rendered through ``T_cam_obj``."""
    rendered = render_point_depth(transform_points(T_cam_obj, points_obj), query.K, query.shape,
                                  splat_px)
    inter, union = _overlap(rendered, query, occlusion_tol_m)
    iou = inter.sum() / max(union.sum(), 1)
    both = inter & (query.depth > 0)
    close = both & (np.abs(rendered - query.depth) < depth_tol_m)
    agree = close.sum() / both.sum() if both.any() else 0.0
    return float(iou * agree)


def fused_scores(hypotheses: list[Hypothesis], query: RGBDView, references: list[RGBDView],
                 cloud: np.ndarray | None = None) -> np.ndarray:
    """(H,) :func:`consistency_score` of the fused reference cloud with the query, per hypothesis
    (the ``fused`` selector, the ICP gate, the estimate's confidence).

    ``cloud``: the :func:`fused_reference_cloud` of ``references`` when the caller has it.
    """
    from coordar.geometry.roc import estimate_diameter

    cloud = fused_reference_cloud(references) if cloud is None else cloud
    splat = max(splat_radius(r, query) for r in references)
    tol = 0.05 * estimate_diameter(query.depth, query.mask, query.K)
    return np.array([consistency_score(cloud, h.T_cam_obj, query, splat, tol)
                     for h in hypotheses])


def nearest_depth(view: RGBDView, window_px: int) -> np.ndarray:
    """HxW float64: the nearest valid depth (m) within a ``window_px`` square around each pixel,
    inf where there is none. Tests against it are lenient at depth edges and sensor dropouts:
    a point is only said to be in free space if it is in front of every surface near its pixel.
    """
    return minimum_filter(np.where(view.depth > 0, view.depth.astype(np.float64), np.inf),
                          size=window_px, mode="nearest")


def pixels_of(points_cam: np.ndarray, K: np.ndarray, shape: tuple[int, int]
              ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Nearest pixels of camera-frame points (N, 3) metres.

    Returns:
        u, v: (N,) int64 column and row (0 where not inside); z: (N,) depths in metres;
        inside: (N,) bool, in front of the camera and inside the ``(H, W)`` image.
    """
    uv, z = project(points_cam, K)
    inside = (z > 1e-6) & np.isfinite(uv).all(axis=1)
    uv = np.where(inside[:, None], np.round(uv), 0.0)
    H, W = shape
    inside &= (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
    uv[~inside] = 0
    return uv[:, 0].astype(np.int64), uv[:, 1].astype(np.int64), z, inside


def seen_through(points_cam: np.ndarray, K: np.ndarray, nearest: np.ndarray, tol_m: float
                 ) -> np.ndarray:
    """(N,) bool: the points a camera saw past, more than ``tol_m`` in front of the surface it
    observed around their pixel (``nearest``, from :func:`nearest_depth`): where such a point
    is, the camera saw empty space. Points outside the image, behind the camera, behind the
    observed surface (hidden) or where the camera measured nothing nearby (unknown) are not.

    Args:
        points_cam: (N, 3) metres in the camera frame. K: 3x3 intrinsics.
        nearest: HxW :func:`nearest_depth` of the camera's view. tol_m: metres.
    """
    return _seen_through_at(*pixels_of(points_cam, K, nearest.shape), nearest, tol_m)


def _seen_through_at(u: np.ndarray, v: np.ndarray, z: np.ndarray, inside: np.ndarray,
                     nearest: np.ndarray, tol_m: float) -> np.ndarray:
    """:func:`seen_through` of points already projected by :func:`pixels_of`."""
    observed = np.where(inside, nearest[v, u], np.inf)
    return inside & np.isfinite(observed) & (z < observed - tol_m)


#: Fewer fused points than this on the query's observed surface scale the score down (a pose
#: that puts the object out of sight contradicts nothing, but explains nothing either).
MIN_SUPPORT_POINTS = 30


#: The factors of the ``fused+color`` score, in the order :func:`fused_color_terms` gives them.
FUSED_COLOR_TERMS = ("free_query", "free_references", "color", "support", "fit")


def fused_color_terms(hypotheses: list[Hypothesis], query: RGBDView,
                      references: list[RGBDView],
                      surface: tuple[np.ndarray, np.ndarray] | None = None,
                      max_query_points: int = 3000) -> dict[str, np.ndarray]:
    """The factors of the ``fused+color`` score of each hypothesis (the module docstring).

    Args:
        hypotheses: the poses to score. query: the query view. references: the posed views.
        surface: the :func:`fused_reference_surface` of ``references`` when the caller has it
            (its colours with the shading divided out, as the query's are here).
        max_query_points: the query's points used (seeded subsample).

    Returns:
        ``{name: (H,) array in [0, 1]}`` for each of :data:`FUSED_COLOR_TERMS`, the colour term
        already raised to the references' :func:`texture_weight`; their product is the score.
        The distance tolerances are 5 % of the diameter estimated from the query (the surface
        fit's 10 % with a single reference).
    """
    from coordar.geometry.roc import estimate_diameter

    cloud, colors = fused_reference_surface(references) if surface is None else surface
    query_colors = shading_free_rgb(query)
    tol = 0.05 * estimate_diameter(query.depth, query.mask, query.K)
    weight = texture_weight(colors)
    query_near = nearest_depth(query, 3)
    reference_near = [nearest_depth(r, 5) for r in references]
    points = query_points(query, max_query_points)
    tree = cKDTree(cloud)
    fit_tol = tol if len(references) >= 2 else 2.0 * tol
    terms = {name: np.zeros(len(hypotheses)) for name in FUSED_COLOR_TERMS}
    for i, h in enumerate(hypotheses):
        cloud_cam = transform_points(h.T_cam_obj, cloud)
        u, v, z, inside = pixels_of(cloud_cam, query.K, query.shape)
        terms["free_query"][i] = 1.0 - (  # one projection serves this test and the colours
            np.count_nonzero(_seen_through_at(u, v, z, inside, query_near, tol))
            / max(np.count_nonzero(inside), 1))
        observed = np.where(inside, query.depth[v, u], 0.0)
        on_surface = inside & query.mask[v, u] & (observed > 0) & (np.abs(z - observed) < tol)
        terms["color"][i] = color_agreement(
            colors[on_surface], query_colors[v[on_surface], u[on_surface]]) ** weight
        points_obj = transform_points(invert(h.T_cam_obj), points)
        carved = np.zeros(len(points_obj), bool)
        for r, near in zip(references, reference_near):
            carved |= seen_through(transform_points(r.T_cam_obj, points_obj), r.K, near, tol)
        terms["free_references"][i] = 1.0 - carved.mean() if len(carved) else 0.0
        terms["support"][i] = min(1.0, np.count_nonzero(on_surface) / MIN_SUPPORT_POINTS)
        terms["fit"][i] = surface_fit(tree, h.T_cam_obj, points, fit_tol)
    return terms


def fused_color_scores(hypotheses: list[Hypothesis], query: RGBDView,
                       references: list[RGBDView],
                       surface: tuple[np.ndarray, np.ndarray] | None = None,
                       max_query_points: int = 3000) -> np.ndarray:
    """(H,) the ``fused+color`` score of each hypothesis: the product of its
    :func:`fused_color_terms` (same arguments)."""
    terms = fused_color_terms(hypotheses, query, references, surface, max_query_points)
    return np.prod([terms[name] for name in FUSED_COLOR_TERMS], axis=0)


def confidence_scores(hypotheses: list[Hypothesis]) -> np.ndarray:
    """(H,) token confidence x inlier ratio (token confidence counts 1 when unavailable)."""
    return np.array([(1.0 if math.isnan(h.token_confidence) else h.token_confidence)
                     * h.inlier_ratio for h in hypotheses])


#: Another hypothesis is a different answer when its pose moves the references' points by more
#: than this fraction of the diameter on average from where the chosen pose puts them: the
#: ADD criterion at 0.1 d, measured on what the estimator has instead of the model.
MARGIN_ADD_FRACTION = 0.1


def selection_margin(hypotheses: list[Hypothesis], best: int, points_obj: np.ndarray,
                     diameter: float, add_fraction: float = MARGIN_ADD_FRACTION) -> float:
    """How clearly the chosen hypothesis beats every different answer, in [0, 1].

    ``1 - s_alt / s_best``: ``s_best`` is the chosen hypothesis's selection score and
    ``s_alt`` the best score among the hypotheses whose pose is a different answer (it moves
    ``points_obj`` more than ``add_fraction`` x ``diameter`` on average from where the chosen
    pose puts them). 1 when there is no different answer; near 0 when one explains the views
    as well, which is how a near-symmetric object seen from a side that does not tell its way
    round shows. Most wrong estimates are such close calls, so the estimate's confidence times
    this margin tells right from wrong far better than the confidence alone (development sets,
    260 cases: AUROC 0.74 -> 0.84 with one reference, 0.59 -> 0.81 with eight).

    Args:
        hypotheses: the scored hypotheses (``Hypothesis.score`` set by :func:`select`:
            non-negative, higher better).
        best: index of the chosen one. points_obj: (N, 3) object-frame points, metres (the
            references' fused surface). diameter: object diameter, metres.
    """
    from coordar.metrics.pose_error import add

    if not 0 <= best < len(hypotheses):
        raise InputError(f"best: index {best} is outside the {len(hypotheses)} hypotheses")
    scores = np.array([h.score for h in hypotheses], np.float64)
    if not np.all(np.isfinite(scores)) or np.any(scores < 0):
        raise InputError("hypotheses: the margin needs finite, non-negative selection scores "
                         "(score them with select() first)")
    if len(points_obj) == 0 or scores[best] <= 0:
        return 0.0
    # a mean distance over 1,000 of the points tells 0.1 d as well as over all of them
    points_obj = np.asarray(points_obj)[::max(1, len(points_obj) // 1000)]
    T_best = hypotheses[best].T_cam_obj
    different = [s for h, s in zip(hypotheses, scores)
                 if add(h.T_cam_obj[:3, :3], h.T_cam_obj[:3, 3], T_best[:3, :3], T_best[:3, 3],
                        points_obj) > add_fraction * diameter]
    if not different:
        return 1.0
    return float(np.clip(1.0 - max(different) / scores[best], 0.0, 1.0))


def check_selector(selector: str, name: str = "selector") -> str:
    """``selector`` if it is one of :data:`SELECTORS`, else an :class:`InputError` naming
    ``name`` (and, for ``oracle``, where the evaluation-only oracle lives)."""
    if selector not in SELECTORS:
        hint = (" (the oracle needs the ground truth: it is the benchmark's, "
                "coordar.bench.oracles.oracle_select)" if selector == "oracle" else "")
        raise InputError(f"{name}: unknown {selector!r}, choose one of {SELECTORS}{hint}")
    return selector


def select(hypotheses: list[Hypothesis], query: RGBDView, references: list[RGBDView],
           selector: str = "miou", surface: tuple[np.ndarray, np.ndarray] | None = None) -> int:
    """Score every hypothesis in place (``Hypothesis.score``) and return the index of the best.

    Args:
        hypotheses: one per usable reference.
        query: the query view (full frame, its mask and depth).
        references: all reference views (posed).
        selector: one of ``SELECTORS``: ``miou`` (the paper's), ``fused``, ``fused+color``,
            ``confidence`` (token confidence x inlier ratio), ``miou+confidence``.
        surface: the :func:`fused_reference_surface` of ``references`` when the caller has it
            (``fused`` and ``fused+color`` use it).
    """
    check_selector(selector)
    if not hypotheses:
        raise InputError("hypotheses: empty")
    if selector == "miou":
        scores = miou_scores(hypotheses, query, references)
    elif selector == "fused":
        scores = fused_scores(hypotheses, query, references,
                              None if surface is None else surface[0])
    elif selector == "fused+color":
        scores = fused_color_scores(hypotheses, query, references, surface)
    elif selector == "confidence":
        scores = confidence_scores(hypotheses)
    else:
        scores = miou_scores(hypotheses, query, references) * (
            0.5 + 0.5 * confidence_scores(hypotheses))
    for h, s in zip(hypotheses, scores):
        h.score = float(s)
    return int(np.argmax(scores))
