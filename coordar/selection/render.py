"""Rendering object points through a pose hypothesis into a view (a z-buffer of splats), and
the pixels they land on.

Every selector and the virtual views draw a point cloud this way rather than a mesh: the
estimator has no mesh, only the references' back-projected points.
"""

from __future__ import annotations

import math

import numpy as np
from scipy.ndimage import minimum_filter

from coordar.geometry.camera import project
from coordar.types import RGBDView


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


def render_point_depth(points_cam: np.ndarray, K: np.ndarray, shape: tuple[int, int],
                       splat_px: int = 1) -> np.ndarray:
    """Z-buffer of camera-frame points (N, 3): HxW float32 nearest depth, 0 where empty.

    Each point covers a square of ``2 * splat_px + 1`` pixels so that a surface sampled at a
    coarser resolution than the target image renders without holes.
    """
    return render_points(points_cam, K, shape, splat_px)[0]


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


def splat_radius(reference: RGBDView, query: RGBDView, max_px: int) -> int:
    """Half side (pixels) of the square a reference point must cover in the query: the ratio of
    the two pixel footprints at the views' median object depths, rounded up, in [1, max_px]."""
    z_ref = float(np.median(reference.depth[reference.mask & (reference.depth > 0)]))
    z_q = float(np.median(query.depth[query.mask & (query.depth > 0)]))
    ratio = (query.K[0, 0] / z_q) / (reference.K[0, 0] / z_ref)
    return int(np.clip(math.ceil(ratio / 2.0), 1, max_px))


def silhouette_overlap(rendered: np.ndarray, query: RGBDView, occlusion_tol_m: float
                       ) -> tuple[np.ndarray, np.ndarray]:
    """Intersection and union (HxW bool) of a rendered depth's silhouette with the query mask.

    Query pixels whose observed depth lies more than ``occlusion_tol_m`` (metres) in front of
    the rendering are hidden by something else in the query: they can neither support nor
    contradict the hypothesis, so they are left out of both.

    Args:
        rendered: HxW depth rendered through a hypothesis (metres, 0 = empty).
        query: the query view (its mask and depth).
    """
    drawn = rendered > 0
    occluded = drawn & ~query.mask & (query.depth > 0) & (query.depth < rendered - occlusion_tol_m)
    return drawn & query.mask, (drawn | query.mask) & ~occluded
