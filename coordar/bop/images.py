"""The image files of a BOP scene: RGB, 16-bit depth and masks, as PNG (OpenCV codecs).

Depth files hold ``uint16`` values ``v`` with ``depth_mm = v * depth_scale``; the scale lives in
``scene_camera.json``, so these functions take it as an argument. Depth comes and goes here in
metres (float32, 0 = invalid): writing rounds to the nearest step of ``depth_scale`` mm, so a
value read back is within ``depth_scale / 2`` mm of the one written. Masks are 8-bit PNGs,
255 inside; any non-zero value reads as inside.
"""

from __future__ import annotations

import os

import cv2
import numpy as np

from coordar.errors import InputError
from coordar.validation import check_depth, check_mask, check_rgb

#: Largest value of a depth PNG.
DEPTH_MAX = np.iinfo(np.uint16).max


def _write(path: str, image: np.ndarray) -> None:
    os.makedirs(os.path.dirname(path) or ".", exist_ok=True)
    ext = os.path.splitext(path)[1]
    ok, buf = cv2.imencode(ext, image, [cv2.IMWRITE_PNG_COMPRESSION, 3] if ext == ".png" else [])
    if not ok:
        raise InputError(f"{path}: could not encode the image")
    tmp = f"{path}.tmp{os.getpid()}{ext}"
    with open(tmp, "wb") as f:
        f.write(buf.tobytes())
    os.replace(tmp, path)


def _read(path: str, flags: int) -> np.ndarray:
    if not os.path.isfile(path):
        raise InputError(f"{path}: missing image")
    image = cv2.imread(path, flags)
    if image is None:
        raise InputError(f"{path}: not a readable image")
    return image


def write_rgb(path: str, rgb: np.ndarray) -> None:
    """Write an HxWx3 uint8 RGB image (PNG, or JPEG for a ``.jpg`` path)."""
    _write(path, cv2.cvtColor(check_rgb(rgb), cv2.COLOR_RGB2BGR))


def read_rgb(path: str) -> np.ndarray:
    """HxWx3 uint8 RGB; a grey-level image is repeated over the three channels."""
    image = _read(path, cv2.IMREAD_UNCHANGED)
    if image.dtype != np.uint8:  # 16-bit colour (some sensors): keep the top byte
        image = (image >> 8).astype(np.uint8) if image.dtype == np.uint16 else image
        if image.dtype != np.uint8:
            raise InputError(f"{path}: expected an 8- or 16-bit image, got {image.dtype}")
    if image.ndim == 2:
        return np.repeat(image[..., None], 3, axis=2)
    if image.shape[2] == 4:
        image = image[..., :3]
    return cv2.cvtColor(image, cv2.COLOR_BGR2RGB)


def write_depth(path: str, depth_m: np.ndarray, depth_scale: float) -> None:
    """Write depth in metres as a uint16 PNG of ``depth_m * 1000 / depth_scale``.

    Raises:
        InputError: a non-PNG path, a non-positive scale, or depth beyond what 16 bits hold at
            this scale (``65535 * depth_scale`` mm): use a larger ``depth_scale``.
    """
    if not path.endswith(".png"):
        raise InputError(f"{path}: depth images must be PNG")
    if not (np.isfinite(depth_scale) and depth_scale > 0):
        raise InputError(f"depth_scale: must be positive, got {depth_scale}")
    depth = check_depth(depth_m, require_valid=False)
    values = np.round(depth.astype(np.float64) * 1000.0 / depth_scale)
    if values.max(initial=0) > DEPTH_MAX:
        raise InputError(f"depth_m: {depth.max():.2f} m exceeds what a 16-bit PNG holds at "
                         f"depth_scale {depth_scale} ({DEPTH_MAX * depth_scale / 1000:.2f} m); "
                         "use a larger depth_scale")
    _write(path, values.astype(np.uint16))


def read_depth(path: str, depth_scale: float) -> np.ndarray:
    """HxW float32 depth in metres (0 = invalid) of a BOP depth PNG."""
    image = _read(path, cv2.IMREAD_UNCHANGED)
    if image.ndim != 2 or image.dtype not in (np.uint16, np.uint8):
        raise InputError(f"{path}: expected a single-channel 16-bit depth image, got "
                         f"{image.dtype} {image.shape}")
    return (image.astype(np.float64) * (float(depth_scale) / 1000.0)).astype(np.float32)


def write_mask(path: str, mask: np.ndarray) -> None:
    """Write an HxW bool mask as an 8-bit PNG (255 inside)."""
    _write(path, check_mask(mask, min_pixels=0).astype(np.uint8) * 255)


def read_mask(path: str) -> np.ndarray:
    """HxW bool: the non-zero pixels of a mask PNG."""
    image = _read(path, cv2.IMREAD_UNCHANGED)
    if image.ndim == 3:
        image = image[..., 0]
    return image > 0
