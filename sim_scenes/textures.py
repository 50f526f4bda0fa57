"""Deterministic procedural textures: the same seed always gives the same image.

Patterns mix smooth noise, stripes, checkers, dots and marble-like veins over a random palette,
so appearance varies across an object's surface as real packaging and household objects do.
Images are written once into a cache folder shared by all processes (PyBullet's ``loadTexture``
wants a file) and reused by path.
"""

from __future__ import annotations

import os
import tempfile

import cv2
import numpy as np

#: Bump when generated textures or meshes change, so stale cache files are never reused.
CACHE_VERSION = "v1"
_PATHS: dict[tuple, str] = {}


def cache_dir() -> str:
    """Folder of generated textures and meshes, shared by worker processes (content is a pure
    function of the file name, written atomically): ``$SIM_SCENES_CACHE`` or a per-user folder
    in the system temporary directory."""
    root = os.environ.get("SIM_SCENES_CACHE") or os.path.join(
        tempfile.gettempdir(), f"sim_scenes_cache_{os.getuid() if hasattr(os, 'getuid') else 0}")
    path = os.path.join(root, CACHE_VERSION)
    os.makedirs(path, exist_ok=True)
    return path


def write_atomic(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` through a temporary file and a rename."""
    tmp = f"{path}.tmp.{os.getpid()}"
    with open(tmp, "wb") as f:
        f.write(data)
    os.replace(tmp, path)


def random_palette(rng: np.random.Generator, n: int) -> np.ndarray:
    """(n, 3) float32 RGB colours in [0, 1]: one random hue family plus contrasting accents."""
    base = rng.uniform(0, 180)
    hues = (base + rng.choice([0, 30, 90, 150, 180], size=n) + rng.normal(0, 12, size=n)) % 180
    sat = rng.uniform(40, 255, size=n)
    val = rng.uniform(70, 255, size=n)
    hsv = np.stack([hues, sat, val], axis=1).astype(np.uint8)[None]
    return cv2.cvtColor(hsv, cv2.COLOR_HSV2RGB)[0].astype(np.float32) / 255.0


def _smooth_noise(rng: np.random.Generator, size: int, cells: int) -> np.ndarray:
    """(size, size) float32 in [0, 1]: random values on a ``cells`` grid, bicubic upsampled."""
    grid = rng.random((cells, cells)).astype(np.float32)
    img = cv2.resize(grid, (size, size), interpolation=cv2.INTER_CUBIC)
    img -= img.min()
    return img / max(float(img.max()), 1e-6)


def _pattern(rng: np.random.Generator, size: int) -> np.ndarray:
    """(size, size) float32 field in [0, 1] of one randomly chosen pattern."""
    v, u = np.mgrid[0:size, 0:size].astype(np.float32) / size
    kind = rng.integers(0, 6)
    angle = rng.uniform(0, np.pi)
    t = u * np.cos(angle) + v * np.sin(angle)
    if kind == 0:  # smooth blobs
        return _smooth_noise(rng, size, int(rng.integers(3, 10)))
    if kind == 1:  # stripes, soft or hard
        f = rng.uniform(3, 14)
        s = 0.5 + 0.5 * np.sin(2 * np.pi * f * t)
        return (s > 0.5).astype(np.float32) if rng.random() < 0.5 else s
    if kind == 2:  # checker
        n = int(rng.integers(3, 12))
        return (((u * n).astype(int) + (v * n).astype(int)) % 2).astype(np.float32)
    if kind == 3:  # dots
        img = np.zeros((size, size), np.float32)
        for _ in range(int(rng.integers(8, 40))):
            c = tuple(int(x) for x in rng.integers(0, size, 2))
            cv2.circle(img, c, int(rng.integers(size // 40 + 1, size // 8)), 1.0, -1)
        return img
    if kind == 4:  # marble veins
        n = _smooth_noise(rng, size, int(rng.integers(3, 7)))
        return 0.5 + 0.5 * np.sin(2 * np.pi * (rng.uniform(2, 6) * t + 2.0 * n))
    # plaid: two stripe families
    f1, f2 = rng.uniform(2, 8, size=2)
    return 0.5 * ((np.sin(2 * np.pi * f1 * u) > 0) + (np.sin(2 * np.pi * f2 * v) > 0)).astype(
        np.float32)


def procedural_texture(seed: int, size: int = 128) -> np.ndarray:
    """(size, size, 3) uint8 RGB texture, a pure function of ``seed``.

    Two or three pattern layers blend a 2-4 colour palette, plus fine grain, so that every part
    of the image carries some structure.
    """
    rng = np.random.default_rng(seed)
    palette = random_palette(rng, int(rng.integers(2, 5)))
    img = np.broadcast_to(palette[0], (size, size, 3)).copy()
    for layer in range(int(rng.integers(2, 4))):
        field = _pattern(rng, size)[..., None]
        color = palette[(layer + 1) % len(palette)]
        alpha = rng.uniform(0.5, 1.0)
        img = img * (1 - alpha * field) + color * (alpha * field)
    img += rng.normal(0, rng.uniform(0.0, 0.04), size=img.shape).astype(np.float32)
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


def label_texture(seed: int, size: int = 128) -> np.ndarray:
    """(size, size, 3) uint8 RGB label-like texture, a pure function of ``seed``.

    Meant for UVs that wrap once around an object (u = azimuth, v = height): a background
    colour, horizontal bands, then a few localised elements that make every azimuth look
    different: colour blocks, printed patches of text-like lines, a logo disc or triangle, a
    barcode, and sometimes a stripe field. Printed strokes are sharp, as on real packaging.
    """
    if size < 16:
        raise ValueError(f"size: expected at least 16 pixels, got {size}")
    rng = np.random.default_rng(seed)
    palette = random_palette(rng, 5)
    ink = np.array([0.05, 0.05, 0.07], np.float32) if rng.random() < 0.6 else palette[4] * 0.3
    img = np.broadcast_to(palette[0], (size, size, 3)).copy()
    for _ in range(int(rng.integers(1, 4))):  # bands across the whole width
        y0 = int(rng.integers(0, size))
        img[y0:y0 + int(rng.integers(size // 32 + 1, size // 4)), :] = palette[
            int(rng.integers(1, 4))]
    if rng.random() < 0.35:  # a stripe field over part of the label
        v, u = np.mgrid[0:size, 0:size].astype(np.float32) / size
        a = rng.uniform(0, np.pi)
        stripes = np.sin(2 * np.pi * rng.uniform(4, 16) * (u * np.cos(a) + v * np.sin(a))) > 0
        x0, x1 = np.sort(rng.integers(0, size, 2))
        region = np.zeros((size, size), bool)
        region[:, x0:x1 + size // 8] = True
        img[stripes & region] = palette[int(rng.integers(1, 5))]
    for _ in range(int(rng.integers(3, 7))):  # localised elements
        w, h = (int(x) for x in rng.integers(size // 8, size // 2, 2))
        x, y = int(rng.integers(0, size - w)), int(rng.integers(0, size - h))
        kind = int(rng.integers(4))
        if kind == 0:  # colour block
            img[y:y + h, x:x + w] = palette[int(rng.integers(1, 5))]
        elif kind == 1:  # printed patch: a light panel with lines of "words"
            img[y:y + h, x:x + w] = palette[int(rng.integers(0, 5))] * 0.3 + 0.7
            line_h = max(1, int(rng.integers(2, 5)) * size // 128)
            for yy in range(y + 2, y + h - line_h, 2 * line_h + 1):
                xx = x + 2
                while xx < x + w - 3:
                    word = int(rng.integers(2, max(3, w // 3)))
                    img[yy:yy + line_h, xx:min(xx + word, x + w - 2)] = ink
                    xx += word + max(1, size // 64)
        elif kind == 2:  # logo: a disc or triangle
            color = tuple(float(c) for c in palette[int(rng.integers(1, 5))])
            c = (x + w // 2, y + h // 2)
            if rng.random() < 0.5:
                cv2.circle(img, c, max(2, min(w, h) // 2), color, -1, cv2.LINE_AA)
            else:
                pts = np.array([[x, y + h], [x + w, y + h], [x + w // 2, y]], np.int32)
                cv2.fillPoly(img, [pts], color, cv2.LINE_AA)
        else:  # barcode: white panel, random bar widths
            img[y:y + h, x:x + w] = 1.0
            xx = x + 1
            while xx < x + w - 1:
                bar = int(rng.integers(1, 4)) * max(1, size // 128)
                if rng.random() < 0.55:
                    img[y + 1:y + h - 1, xx:min(xx + bar, x + w - 1)] = ink
                xx += bar
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


def wood_texture(seed: int, size: int = 256) -> np.ndarray:
    """(size, size, 3) uint8 table-top texture: wood grain, stone, fabric or plain, by seed."""
    rng = np.random.default_rng(seed)
    kind = rng.integers(0, 4)
    v, u = np.mgrid[0:size, 0:size].astype(np.float32) / size
    if kind == 0:  # wood grain
        n = _smooth_noise(rng, size, 6)
        field = 0.5 + 0.5 * np.sin(2 * np.pi * (rng.uniform(8, 25) * v + 3 * n))
        c0 = np.array([rng.uniform(0.35, 0.7), rng.uniform(0.2, 0.45), rng.uniform(0.05, 0.2)])
        c1 = c0 * rng.uniform(0.55, 0.8)
    elif kind == 1:  # speckled stone
        field = 0.6 * _smooth_noise(rng, size, 24) + 0.4 * rng.random((size, size)).astype(
            np.float32)
        g = rng.uniform(0.3, 0.8)
        c0 = np.array([g, g, g]) * rng.uniform(0.85, 1.0, 3)
        c1 = c0 * 0.6
    elif kind == 2:  # woven fabric / tiles
        n = int(rng.integers(6, 20))
        field = 0.5 * ((np.sin(2 * np.pi * n * u) > 0) ^ (np.sin(2 * np.pi * n * v) > 0))
        field = field.astype(np.float32) + 0.3 * _smooth_noise(rng, size, 12)
        c0, c1 = random_palette(rng, 2)
    else:  # plain with mild mottling
        field = _smooth_noise(rng, size, 10) * 0.3
        c0, c1 = random_palette(rng, 2)
    field = np.clip(field, 0, 1)[..., None]
    img = c0 * (1 - field) + c1 * field
    return (np.clip(img, 0, 1) * 255).astype(np.uint8)


#: Texture kinds of :func:`texture_file`: kind -> image function of (seed, size).
TEXTURE_KINDS = {"object": procedural_texture, "table": wood_texture, "label": label_texture}


def texture_file(kind: str, seed: int, size: int) -> str:
    """Path of a PNG of texture ``kind`` ('object', 'table' or 'label', see
    :data:`TEXTURE_KINDS`) for ``seed``; created on first use in :func:`cache_dir`."""
    if kind not in TEXTURE_KINDS:
        raise ValueError(f"kind: expected one of {', '.join(TEXTURE_KINDS)}, got {kind!r}")
    key = (kind, int(seed), int(size))
    path = _PATHS.get(key)
    if path is not None:
        return path
    path = os.path.join(cache_dir(), f"{kind}_{seed}_{size}.png")
    if not os.path.exists(path):
        img = TEXTURE_KINDS[kind](seed, size)
        ok, buf = cv2.imencode(".png", img[..., ::-1])
        write_atomic(path, buf.tobytes())
    _PATHS[key] = path
    return path


def uniform_color(seed: int) -> tuple[float, float, float, float]:
    """A random but deterministic RGBA colour for a uniform-colour object variant."""
    rgb = random_palette(np.random.default_rng(seed), 1)[0]
    return (float(rgb[0]), float(rgb[1]), float(rgb[2]), 1.0)
