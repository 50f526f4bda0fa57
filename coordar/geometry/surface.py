"""Points on the surface of a triangle mesh."""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError
from coordar.validation import check_points


def sample_surface(vertices: np.ndarray, faces: np.ndarray, n: int,
                   rng: np.random.Generator) -> np.ndarray:
    """(n, 3) float64 points drawn uniformly by area on a mesh, in the vertices' frame and unit.

    Args:
        vertices: (V, 3) positions. faces: (F, 3) integer vertex indices.
        n: number of points (> 0). rng: the only source of randomness.
    """
    v = check_points(vertices, "vertices", min_count=3)
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise InputError(f"faces: expected (F, 3) integers, got {f.shape} {f.dtype}")
    if len(f) == 0 or f.min() < 0 or f.max() >= len(v):
        raise InputError(f"faces: expected indices in [0, {len(v) - 1}]")
    if n <= 0:
        raise InputError(f"n: must be positive, got {n}")
    tri = v[f]  # (F, 3, 3)
    area = 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)
    if not area.sum() > 0:
        raise InputError("faces: the mesh has no area")
    idx = rng.choice(len(f), size=n, p=area / area.sum())
    r1, r2 = rng.random(n), rng.random(n)
    s = np.sqrt(r1)
    w = np.stack([1 - s, s * (1 - r2), s * r2], axis=1)  # (n, 3) barycentric, uniform on a triangle
    return np.einsum("nk,nkd->nd", w, tri[idx])  # (n, 3)
