"""Zoom-in crops: a square window around the mask's bounding box resized to the network size.

The crop is one affine pixel map ``A`` (3x3): a pixel ``(u, v)`` of the full image lands at
``A @ [u, v, 1]`` in the crop, with pixel centres at integer coordinates on both sides. The
crop's intrinsics are exactly ``K_crop = A @ K``. Depth, masks and ROC maps are resampled by
nearest neighbour (never interpolated: mixing foreground and background depth invents points);
only RGB is bilinear.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from coordar.errors import InputError
from coordar.validation import check_mask


@dataclass(frozen=True)
class CropBox:
    """A square window of side ``size`` pixels with its top-left corner at ``(x0, y0)``
    (fractional pixels allowed; may extend beyond the image, which is then padded with 0)."""

    x0: float
    y0: float
    size: float


def square_box_from_mask(mask: np.ndarray, padding: float = 1.4) -> CropBox:
    """Square box centred on the mask's bounding box, side = ``padding`` x its longer edge."""
    mask = check_mask(mask, min_pixels=1)
    if padding < 1.0:
        raise InputError(f"padding: must be >= 1, got {padding}")
    v, u = np.nonzero(mask)
    u0, u1, v0, v1 = u.min() - 0.5, u.max() + 0.5, v.min() - 0.5, v.max() + 0.5
    side = max(u1 - u0, v1 - v0) * padding
    cu, cv = (u0 + u1) / 2.0, (v0 + v1) / 2.0
    return CropBox(x0=cu - side / 2.0, y0=cv - side / 2.0, size=side)


def crop_affine(box: CropBox, out_size: int) -> np.ndarray:
    """3x3 pixel map from the full image into an ``out_size`` x ``out_size`` crop.

    A pixel's area ``[u - 0.5, u + 0.5]`` scales by ``s = out_size / box.size``; so
    ``u' = (u + 0.5 - x0) * s - 0.5``.
    """
    if out_size <= 0 or box.size <= 0:
        raise InputError(f"out_size and box.size must be positive, got {out_size}, {box.size}")
    s = out_size / box.size
    return np.array([
        [s, 0.0, (0.5 - box.x0) * s - 0.5],
        [0.0, s, (0.5 - box.y0) * s - 0.5],
        [0.0, 0.0, 1.0],
    ])


def warp_image(image: np.ndarray, A: np.ndarray, out_size: int, nearest: bool) -> np.ndarray:
    """Resample ``image`` (HxW or HxWxC) through the pixel map ``A``; outside the image -> 0."""
    interp = cv2.INTER_NEAREST if nearest else cv2.INTER_LINEAR
    src = np.ascontiguousarray(image)
    is_bool = src.dtype == bool
    if is_bool:
        src = src.astype(np.uint8)
    out = cv2.warpAffine(
        src, A[:2].astype(np.float64), (out_size, out_size), flags=interp,
        borderMode=cv2.BORDER_CONSTANT, borderValue=0,
    )
    if out.ndim == 2 and image.ndim == 3:  # cv2 drops a trailing channel of size 1
        out = out[..., None]
    return out.astype(bool) if is_bool else out


def crop_intrinsics(K: np.ndarray, A: np.ndarray) -> np.ndarray:
    """Intrinsics of the crop: ``A @ K``."""
    return A @ np.asarray(K, dtype=np.float64)
