"""What the posed views show of the object: each reference's visible surface mapped into the
object frame by its known pose, all of them fused into one cloud, and the query's own points.

This is all the estimator knows of the object's shape (it has no mesh): the selectors render
and compare these points, ICP aligns the query onto the fused cloud, and the virtual views are
this surface seen from turned cameras.
"""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError
from coordar.geometry.camera import backproject
from coordar.geometry.transforms import invert, transform_points
from coordar.selection.config import SelectionConfig
from coordar.selection.shading import shading_free_colors
from coordar.types import RGBDView


def reference_surface(reference: RGBDView, max_points: int | None, seed: int = 0,
                      shading_free: bool = False,
                      config: SelectionConfig = SelectionConfig()
                      ) -> tuple[np.ndarray, np.ndarray]:
    """The reference's visible surface in the object frame, subsampled to ``max_points``
    (seeded; None = every valid pixel).

    Args:
        reference: a posed view (``T_cam_obj`` set).
        shading_free: the colours with the view's shading divided out
            (:func:`coordar.selection.shading.shading_free_colors`, fitted with ``config``)
            instead of its RGB; the points are the same either way.

    Returns:
        points: (N, 3) metres in the object frame.
        colors: (N, 3) float32 RGB in [0, 1] of those points in the reference image (shading
        free: about 1 where the albedo is the object's mean, unbounded).
    """
    if reference.T_cam_obj is None:
        raise InputError("reference.T_cam_obj: a reference view needs its known object pose")
    points, pixels = backproject(reference.depth, reference.K, reference.mask)
    u, v = pixels[:, 0], pixels[:, 1]
    colors = (shading_free_colors(reference, u, v, config).astype(np.float32) if shading_free
              else reference.rgb[v, u].astype(np.float32) / 255.0)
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


def fused_reference_surface(references: list[RGBDView], shading_free: bool = True,
                            config: SelectionConfig = SelectionConfig()
                            ) -> tuple[np.ndarray, np.ndarray]:
    """Object-frame points (N, 3) of every reference together and their colours (N, 3).

    Each reference is subsampled to ``config.fused_points``, and so is the union (seeded). The
    colours have each view's shading divided out by default, as the colour term of
    ``fused+color`` compares them (``shading_free`` as in :func:`reference_surface`; the same
    points either way).
    """
    max_points = config.fused_points
    parts = [reference_surface(r, max_points, shading_free=shading_free, config=config)
             for r in references]
    cloud = np.concatenate([p for p, _ in parts])
    colors = np.concatenate([c for _, c in parts])
    if len(cloud) > max_points:
        keep = np.random.default_rng(0).choice(len(cloud), max_points, replace=False)
        cloud, colors = cloud[keep], colors[keep]
    return cloud, colors


def fused_reference_cloud(references: list[RGBDView],
                          config: SelectionConfig = SelectionConfig()) -> np.ndarray:
    """(N, 3) object-frame points of every reference together: the points of
    :func:`fused_reference_surface`, without their colours."""
    return fused_reference_surface(references, shading_free=False, config=config)[0]
