"""Zoom-in preprocessing of whole views into network-sized crops (pipeline step 1)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordar.geometry.crop import (
    CropBox, crop_affine, crop_intrinsics, square_box_from_mask, warp_image,
)
from coordar.types import RGBDView


@dataclass(frozen=True)
class CroppedView:
    """A view resampled into an ``R x R`` zoom-in crop; background cleaned by the mask.

    Attributes:
        rgb: RxRx3 uint8 (0 outside the mask). depth: RxR float32 metres (0 outside the mask).
        mask: RxR bool. K: 3x3 crop intrinsics. A: 3x3 full-image -> crop pixel map.
        box: the crop window in full-image pixels.
        T_cam_obj: the view's object pose (4x4), None when unknown: a crop moves the principal
            point, not the camera.
    """

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    K: np.ndarray
    A: np.ndarray
    box: CropBox
    T_cam_obj: np.ndarray | None = None


def zoom_in(view: RGBDView, size: int = 128, padding: float = 1.4,
            clean_background: bool = True) -> CroppedView:
    """Crop ``view`` around its mask (square, ``padding`` x the box) and resize to ``size``.

    Depth and mask are resampled by nearest neighbour, RGB bilinearly; ``K`` is updated exactly.
    """
    box = square_box_from_mask(view.mask, padding)
    A = crop_affine(box, size)
    rgb = warp_image(view.rgb, A, size, nearest=False)
    depth = warp_image(view.depth, A, size, nearest=True)
    mask = warp_image(view.mask, A, size, nearest=True) & (depth > 0)
    if clean_background:
        rgb = rgb * mask[..., None].astype(np.uint8)
        depth = np.where(mask, depth, 0.0).astype(np.float32)
    return CroppedView(rgb=rgb, depth=depth, mask=mask, K=crop_intrinsics(view.K, A), A=A, box=box,
                       T_cam_obj=view.T_cam_obj)
