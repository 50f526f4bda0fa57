"""Free space: where a camera saw past a point, no surface can be there.

A view's depth says more than where the surface is: everything in front of it, along each
pixel's ray, is empty. A pose hypothesis that puts object surface there is contradicted by that
view; surface behind the observed depth (hidden) or where the view measured nothing is not.
"""

from __future__ import annotations

import cv2
import numpy as np

from coordar.selection.render import pixels_of
from coordar.types import RGBDView


def nearest_depth(view: RGBDView, window_px: int) -> np.ndarray:
    """HxW float32: the nearest valid depth (m) within a ``window_px`` square around each pixel,
    inf where there is none. Tests against it are lenient at depth edges and sensor dropouts:
    a point is only said to be in free space if it is in front of every surface near its pixel.
    """
    # in the depth's own float32: a minimum picks one of its values, so nothing is rounded; an
    # erosion with a square kernel is that minimum, the image's edge repeated beyond it
    depth = np.where(view.depth > 0, view.depth.astype(np.float32), np.inf)
    return cv2.erode(depth, np.ones((window_px, window_px), np.uint8),
                     borderType=cv2.BORDER_REPLICATE)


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
    return seen_through_pixels(*pixels_of(points_cam, K, nearest.shape), nearest, tol_m)


def seen_through_pixels(u: np.ndarray, v: np.ndarray, z: np.ndarray, inside: np.ndarray,
                        nearest: np.ndarray, tol_m: float) -> np.ndarray:
    """:func:`seen_through` of points already projected by
    :func:`~coordar.selection.render.pixels_of` (its ``u, v, z, inside``)."""
    observed = np.where(inside, nearest[v, u].astype(np.float64), np.inf)
    return inside & np.isfinite(observed) & (z < observed - tol_m)
