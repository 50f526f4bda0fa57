"""``models_info.json`` entries: extents, diameter and the symmetries of a model.

An entry holds, in millimetres, ``min_x, min_y, min_z`` and ``size_x, size_y, size_z`` (the
axis-aligned box of the vertices), ``diameter`` (the largest distance between two vertices)
and, when the object has them, ``symmetries_discrete`` (a list of 4x4 model-frame transforms,
each saved row-wise as 16 numbers, translation in mm, the identity left out) and
``symmetries_continuous`` (a list of ``{"axis": [x, y, z], "offset": [x, y, z] mm}``).

:func:`find_discrete_symmetries` looks for the symmetries a model really has among the 24
rotations that map the axes of its bounding box onto each other (about the box centre): the
ones under which every surface point lands back on the surface. That is what a box-like
object (a cube, a brick) has; other symmetries, continuous ones above all, are not searched.
"""

from __future__ import annotations

import itertools

import numpy as np

from coordar.errors import InputError
from coordar.geometry.surface import sample_surface
from coordar.validation import check_points

#: A symmetry must map every sampled surface point within this fraction of the diameter of
#: the surface.
SYMMETRY_TOLERANCE = 0.01


def diameter(vertices: np.ndarray) -> float:
    """Largest distance between two of the (N, 3) points, in their units (exact, O(N^2) in
    blocks over the points of the convex hull when there are many)."""
    pts = check_points(vertices, "vertices", min_count=2)
    if len(pts) > 2000:
        from scipy.spatial import ConvexHull, QhullError

        try:
            pts = pts[ConvexHull(pts).vertices]
        except QhullError:  # flat or degenerate: every point is kept
            pass
    best = 0.0
    for i in range(0, len(pts), 1024):
        block = pts[i:i + 1024]
        d2 = ((block[:, None, :] - pts[None, :, :]) ** 2).sum(-1)
        best = max(best, float(d2.max()))
    return float(np.sqrt(best))


def model_info(vertices_mm: np.ndarray, symmetries_discrete: list[np.ndarray] = (),
               symmetries_continuous: list[dict] = ()) -> dict:
    """The ``models_info.json`` entry of a model whose (V, 3) vertices are in millimetres.

    Args:
        vertices_mm: model vertices, millimetres, model frame.
        symmetries_discrete: 4x4 transforms (translation in mm), identity excluded.
        symmetries_continuous: ``{"axis": (3,), "offset": (3,) mm}`` dicts.
    """
    v = check_points(vertices_mm, "vertices_mm", min_count=3)
    lo, size = v.min(axis=0), v.max(axis=0) - v.min(axis=0)
    info = {"diameter": diameter(v), "min_x": float(lo[0]), "min_y": float(lo[1]),
            "min_z": float(lo[2]), "size_x": float(size[0]), "size_y": float(size[1]),
            "size_z": float(size[2])}
    if len(symmetries_discrete):
        info["symmetries_discrete"] = [np.asarray(S, dtype=np.float64).reshape(-1).tolist()
                                       for S in symmetries_discrete]
    if len(symmetries_continuous):
        info["symmetries_continuous"] = [
            {"axis": [float(a) for a in s["axis"]], "offset": [float(o) for o in s["offset"]]}
            for s in symmetries_continuous]
    return info


def symmetries_of(info: dict, where: str) -> list[np.ndarray]:
    """The discrete symmetries of a ``models_info.json`` entry as 4x4 transforms in metres."""
    out = []
    for i, flat in enumerate(info.get("symmetries_discrete", [])):
        S = np.asarray(flat, dtype=np.float64).reshape(-1)
        if S.size != 16 or not np.isfinite(S).all():
            raise InputError(f"{where}: symmetries_discrete[{i}] must hold 16 numbers")
        S = S.reshape(4, 4).copy()
        S[:3, 3] /= 1000.0
        out.append(S)
    return out


def _box_rotations() -> list[np.ndarray]:
    """The 24 proper rotations that permute the coordinate axes with signs, identity first."""
    out = []
    for perm in itertools.permutations(range(3)):
        for signs in itertools.product((1.0, -1.0), repeat=3):
            R = np.zeros((3, 3))
            R[range(3), perm] = signs
            if np.linalg.det(R) > 0:
                out.append(R)
    out.sort(key=lambda R: -np.trace(R))  # the identity (trace 3) first
    return out


def find_discrete_symmetries(vertices: np.ndarray, faces: np.ndarray, samples: int = 3000,
                             tolerance: float = SYMMETRY_TOLERANCE, seed: int = 0
                             ) -> list[np.ndarray]:
    """The non-identity box symmetries of a mesh (see the module docstring).

    Args:
        vertices: (V, 3) model vertices (any unit; the result's translations share it).
        faces: (F, 3) triangle vertex indices.
        samples: surface points tested per candidate (plus every vertex).
        tolerance: largest allowed point-to-surface distance, as a fraction of the diameter.

    Returns:
        4x4 transforms ``S`` (rotation about the box centre) with ``S`` applied to the model
        giving the same surface; empty for an asymmetric model.
    """
    import open3d as o3d

    v = check_points(vertices, "vertices", min_count=3)
    f = np.asarray(faces)
    if f.ndim != 2 or f.shape[1] != 3 or not np.issubdtype(f.dtype, np.integer):
        raise InputError(f"faces: expected (F, 3) integers, got {f.shape}")
    centre = (v.min(axis=0) + v.max(axis=0)) / 2
    pts = np.concatenate([v, sample_surface(v, f, samples, np.random.default_rng(seed))])
    scene = o3d.t.geometry.RaycastingScene()
    scene.add_triangles(o3d.core.Tensor(v.astype(np.float32)),
                        o3d.core.Tensor(f.astype(np.uint32)))
    limit = tolerance * diameter(v)
    out = []
    for R in _box_rotations()[1:]:
        moved = (pts - centre) @ R.T + centre
        dist = scene.compute_distance(o3d.core.Tensor(moved.astype(np.float32))).numpy()
        if float(dist.max()) <= limit:
            S = np.eye(4)
            S[:3, :3], S[:3, 3] = R, centre - R @ centre
            out.append(S)
    return out
