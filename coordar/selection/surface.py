"""What the posed views show of the object: each reference's visible surface mapped into the
object frame by its known pose, all of them fused into one cloud, and the query's own points.

This is all the estimator knows of the object's shape (it has no mesh): the selectors render
and compare these points, ICP aligns the query onto the fused cloud, and the virtual views are
this surface seen from turned cameras.
"""

from __future__ import annotations

from functools import cached_property

import numpy as np

from coordar.errors import InputError
from coordar.geometry.camera import backproject
from coordar.geometry.transforms import invert, transform_points
from coordar.selection.config import SelectionConfig
from coordar.selection.free_space import nearest_depth
from coordar.selection.shading import shading_free_colors
from coordar.types import RGBDView


def _visible_points(reference: RGBDView, max_points: int | None, seed: int
                    ) -> tuple[np.ndarray, np.ndarray]:
    """``(points, pixels)``: the reference's masked points with depth in the object frame
    (N, 3) metres and their ``(u, v)`` pixels (N, 2), subsampled to ``max_points`` (seeded;
    None = all)."""
    if reference.T_cam_obj is None:
        raise InputError("reference.T_cam_obj: a reference view needs its known object pose")
    points, pixels = backproject(reference.depth, reference.K, reference.mask)
    if max_points is not None and len(points) > max_points:
        keep = np.random.default_rng(seed).choice(len(points), max_points, False)
        points, pixels = points[keep], pixels[keep]
    return transform_points(invert(reference.T_cam_obj), points), pixels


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
    points, pixels = _visible_points(reference, max_points, seed)
    return points, _colors(reference, pixels, shading_free, config)


def _colors(reference: RGBDView, pixels: np.ndarray, shading_free: bool,
            config: SelectionConfig) -> np.ndarray:
    """(N, 3) float32 colours of the reference's ``pixels`` (N, 2) ``(u, v)``: RGB in [0, 1],
    or with the view's shading divided out."""
    u, v = pixels[:, 0], pixels[:, 1]
    if shading_free:
        return shading_free_colors(reference, u, v, config).astype(np.float32)
    return reference.rgb[v, u].astype(np.float32) / 255.0


def query_points(query: RGBDView, max_points: int, seed: int = 0) -> np.ndarray:
    """The query's object points (N, 3) in its camera frame, metres: every masked pixel with
    depth, subsampled to ``max_points`` (seeded) when there are more."""
    points, _ = backproject(query.depth, query.K, query.mask)
    if len(points) > max_points:
        points = points[np.random.default_rng(seed).choice(len(points), max_points, False)]
    return points


class FusedSurface:
    """The references' visible surfaces in the object frame fused into one cloud, and the
    colours of its points.

    Each reference is subsampled to ``config.fused_points``, and so is the union (seeded).
    ``cloud`` is made at once; the colours and the free space each reference saw when first
    read, since dividing a view's shading out is a fit of about 8 ms per reference that only
    the colour-aware selector needs.

    Attributes:
        cloud: (N, 3) object-frame points, metres.
        colors: (N, 3) float32 their colours with each view's shading divided out, as the
            colour term of ``fused+color`` compares them (about 1 where the albedo is the
            object's mean, unbounded).
        rgb: (N, 3) float32 their plain RGB colours in [0, 1].

    Raises:
        InputError: a reference without ``T_cam_obj``.
    """

    def __init__(self, references: list[RGBDView], config: SelectionConfig = SelectionConfig()):
        self.references, self.config = list(references), config
        parts = [_visible_points(r, config.fused_points, 0) for r in self.references]
        self._pixels = [pixels for _, pixels in parts]
        cloud = np.concatenate([points for points, _ in parts])
        self._keep = (np.random.default_rng(0).choice(len(cloud), config.fused_points,
                                                      replace=False)
                      if len(cloud) > config.fused_points else np.arange(len(cloud)))
        self.cloud = cloud[self._keep]
        self._nearest: dict[int, list[np.ndarray]] = {}

    def _fused_colors(self, shading_free: bool) -> np.ndarray:
        return np.concatenate([_colors(r, pixels, shading_free, self.config)
                               for r, pixels in zip(self.references, self._pixels)])[self._keep]

    @cached_property
    def colors(self) -> np.ndarray:
        return self._fused_colors(shading_free=True)

    @cached_property
    def rgb(self) -> np.ndarray:
        return self._fused_colors(shading_free=False)

    def nearest_depths(self, window_px: int) -> list[np.ndarray]:
        """Each reference's :func:`~coordar.selection.free_space.nearest_depth` over a
        ``window_px`` square (HxW float32 metres), made once per window: where each reference
        saw past, no surface can be."""
        if window_px not in self._nearest:
            self._nearest[window_px] = [nearest_depth(r, window_px) for r in self.references]
        return self._nearest[window_px]


def fused_reference_cloud(references: list[RGBDView],
                          config: SelectionConfig = SelectionConfig()) -> np.ndarray:
    """(N, 3) object-frame points of every reference together: :class:`FusedSurface`'s
    ``cloud``."""
    return FusedSurface(references, config).cloud
