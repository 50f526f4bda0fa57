"""Dividing a view's shading out of its colours, so that colours compare texture with texture.

Every view is lit by its own lights. On a textured object the shading (which faces are bright)
often varies more than the texture does, and a raw colour correlation between a reference and
the query then rewards a pose that puts the references' bright faces on the query's bright faces
rather than their texture where it belongs.

The model is the simplest that explains most of the shading of a rendered object: the luminance
of each object pixel is ``albedo x (a + b . n)``, an ambient level plus a light linear in the
surface normal ``n`` (the first-order spherical-harmonic approximation of distant lighting),
with ``n`` from the view's own depth. ``a`` and ``b`` are fitted by least squares
over the object's pixels, the texture acting as noise, and the colours are divided by the fitted
shading. Colours compared this way ignore a gain per view (as the correlation already did) and
how each face is lit. The smoothing window of the normals and the floor of the shading are
fields of :class:`~coordar.selection.config.SelectionConfig`.
"""

from __future__ import annotations

import numpy as np

from coordar.geometry.camera import normal_map
from coordar.selection.config import SelectionConfig
from coordar.types import RGBDView


def lambertian_shading(view: RGBDView, config: SelectionConfig = SelectionConfig()
                       ) -> np.ndarray:
    """HxW float64 fitted shading ``a + b . n`` of the view's object pixels (1 elsewhere).

    Args:
        view: any view; its mask and depth say where the object is.
        config: ``normal_window_box`` (the normals' smoothing window) and ``shading_floor``.

    Returns:
        The shading in the units of the luminance (mean of R, G, B in [0, 1]); 1 outside the
        mask's valid pixels, and 1 everywhere when there are too few of them to fit (< 16).
    """
    valid = view.mask & (view.depth > 0)
    shading = np.ones(view.shape, np.float64)
    v, u = np.nonzero(valid)
    if len(v) < 16:
        return shading
    extent = max(np.ptp(v), np.ptp(u)) + 1
    window = max(3, int(round(config.normal_window_box * extent)) | 1)
    # the normals of the object's box alone (the filters cost by the pixel): K moves with it
    v0, u0 = max(v.min() - window, 0), max(u.min() - window, 0)
    v1, u1 = v.max() + window + 1, u.max() + window + 1
    K_box = view.K.copy()
    K_box[0, 2] -= u0
    K_box[1, 2] -= v0
    normals = normal_map(view.depth[v0:v1, u0:u1], K_box, valid[v0:v1, u0:u1],
                         window)[v - v0, u - u0]
    luminance = view.rgb[v, u].astype(np.float64).mean(axis=1) / 255.0
    design = np.concatenate([np.ones((len(v), 1)), normals], axis=1)
    coef, *_ = np.linalg.lstsq(design, luminance, rcond=None)
    floor = config.shading_floor * max(float(luminance.mean()), 1e-3)
    shading[v, u] = np.maximum(design @ coef, floor)
    return shading


def shading_free_colors(view: RGBDView, u: np.ndarray, v: np.ndarray,
                        config: SelectionConfig = SelectionConfig()) -> np.ndarray:
    """(N, 3) float64 colours of the pixels ``(u, v)`` (N,) with the view's
    :func:`lambertian_shading` divided out: RGB in [0, 1] over the shading, about 1 where the
    albedo is the object's mean and not bounded by 1 (plain RGB off the object's pixels)."""
    return (view.rgb[v, u] / 255.0) / lambertian_shading(view, config)[v, u][:, None]


def shading_free_rgb(view: RGBDView, config: SelectionConfig = SelectionConfig()) -> np.ndarray:
    """HxWx3 float64: :func:`shading_free_colors` on the object's pixels, plain RGB in [0, 1]
    elsewhere."""
    rgb = view.rgb / 255.0
    v, u = np.nonzero(view.mask & (view.depth > 0))
    rgb[v, u] = shading_free_colors(view, u, v, config)
    return rgb
