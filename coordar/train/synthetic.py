"""Tiny analytic pair datasets for tests and smoke runs (no renderer, no download).

Each object is a textured ellipsoid rendered by exact ray casting in numpy: depth is the first
ray-ellipsoid intersection, colour a smooth function of the object-frame surface point (so the
RGB image carries the correspondence information a real texture does). The arrays have the keys
and conventions of ``coordar.data.pairs.PairDataset`` stacked (``ref_rgb``, ``qry_rgb`` (N,R,R,3)
uint8; ``*_depth`` (N,R,R) float32 metres; ``*_mask`` (N,R,R) bool; ``*_K`` (N,3,3);
``*_T_cam_obj`` (N,4,4); ``diameter``, ``rot_deg``, ``visib_fract``, ``object_id`` (N,)).
"""

from __future__ import annotations

import numpy as np


def _random_rotation(rng: np.random.Generator) -> np.ndarray:
    q = rng.normal(size=4)
    q /= np.linalg.norm(q)
    x, y, z, w = q
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
        [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
        [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
    ])


def _axis_angle(axis: np.ndarray, angle: float) -> np.ndarray:
    axis = axis / np.linalg.norm(axis)
    Kx = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(angle) * Kx + (1 - np.cos(angle)) * Kx @ Kx


def render_ellipsoid(radii: np.ndarray, T_cam_obj: np.ndarray, K: np.ndarray, size: int,
                     texture_phase: np.ndarray, rng: np.random.Generator
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Ray-cast one textured ellipsoid. Returns rgb (R,R,3) uint8 with a noisy background,
    depth (R,R) float32 metres (0 off the object) and mask (R,R) bool."""
    v, u = np.mgrid[0:size, 0:size].astype(np.float64)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
    o = (R.T @ -t) / radii  # camera centre in the unit-sphere frame, (3,)
    d = (rays @ R) / radii  # (R, R, 3) ray directions in that frame
    a = (d * d).sum(-1)
    b = 2 * (d @ o)
    c = o @ o - 1
    disc = b * b - 4 * a * c
    hit = disc > 0
    s = np.where(hit, (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a), 0.0)  # z-depth (rays z=1)
    hit &= s > 0
    p_obj = (o + s[..., None] * d) * radii  # (R, R, 3) surface points in the object frame
    freq = 40.0 / radii.max()
    colour = 0.5 + 0.5 * np.sin(freq * p_obj * np.array([1.0, 1.3, 0.7]) + texture_phase)
    bg = rng.uniform(0, 1, size=3) * 0.6 + rng.uniform(0, 0.4, size=(size, size, 3))
    rgb = np.where(hit[..., None], colour, bg)
    depth = np.where(hit, s, 0.0).astype(np.float32)
    return (rgb * 255).clip(0, 255).astype(np.uint8), depth, hit


def make_pairs(n: int, size: int = 128, seed: int = 0, max_rot_deg: float = 60.0,
               n_objects: int | None = None) -> dict[str, np.ndarray]:
    """``n`` reference/query pairs of random ellipsoids seen from two camera poses.

    Args:
        n: number of pairs. size: crop resolution R. seed: RNG seed.
        max_rot_deg: largest relative rotation between the two views.
        n_objects: distinct objects cycled through (default: one per pair).
    """
    rng = np.random.default_rng(seed)
    n_objects = n_objects or n
    shapes = [(rng.uniform(0.03, 0.06, size=3), rng.uniform(0, 2 * np.pi, size=3))
              for _ in range(n_objects)]
    f = size * 3.2
    K = np.array([[f, 0, (size - 1) / 2], [0, f, (size - 1) / 2], [0, 0, 1.0]])
    keys = ["ref_rgb", "qry_rgb", "ref_depth", "qry_depth", "ref_mask", "qry_mask", "ref_K",
            "qry_K", "ref_T_cam_obj", "qry_T_cam_obj", "diameter", "rot_deg", "visib_fract",
            "object_id"]
    out: dict[str, list] = {k: [] for k in keys}
    for i in range(n):
        radii, phase = shapes[i % n_objects]
        R_ref = _random_rotation(rng)
        angle = np.deg2rad(rng.uniform(0, max_rot_deg))
        R_qry = _axis_angle(rng.normal(size=3), angle) @ R_ref
        views = {}
        for name, R in (("ref", R_ref), ("qry", R_qry)):
            T = np.eye(4)
            T[:3, :3] = R
            T[:3, 3] = [rng.uniform(-0.005, 0.005), rng.uniform(-0.005, 0.005),
                        rng.uniform(0.45, 0.55)]
            rgb, depth, mask = render_ellipsoid(radii, T, K, size, phase, rng)
            views[name] = (rgb, depth, mask, T)
        for name, (rgb, depth, mask, T) in views.items():
            out[f"{name}_rgb"].append(rgb)
            out[f"{name}_depth"].append(depth)
            out[f"{name}_mask"].append(mask)
            out[f"{name}_K"].append(K.copy())
            out[f"{name}_T_cam_obj"].append(T)
        out["diameter"].append(2 * radii.max())
        out["rot_deg"].append(np.rad2deg(angle))
        out["visib_fract"].append(1.0)
        out["object_id"].append(i % n_objects)
    arrays = {k: np.stack(v) for k, v in out.items()}
    for k in ("ref_depth", "qry_depth", "diameter", "rot_deg", "visib_fract"):
        arrays[k] = arrays[k].astype(np.float32)
    arrays["object_id"] = arrays["object_id"].astype(np.int64)
    return arrays


def save_pairs(path, arrays: dict[str, np.ndarray]) -> None:
    """Write stacked pair arrays as one ``.npz`` (readable by :func:`coordar.train.data.load_pair_arrays`)."""
    np.savez(path, **arrays)
