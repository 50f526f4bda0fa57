"""VSD, the Visible Surface Discrepancy (Hodan et al. ECCV 2016; BOP19 variant).

The model is rendered under the estimated and the ground-truth pose; both renderings and the test
depth are turned into *distance* maps (distance from the optical centre, as BOP does, not
z-depth). Visibility masks come from comparing each rendering with the test depth: a rendered
pixel is visible where it is not behind the test surface by more than ``delta``, or where the
test depth is missing (BOP19 mode). The error for a misalignment tolerance ``tau`` is

    e(tau) = ( #{p in V_gt & V_est : |D_gt(p) - D_est(p)| / d >= tau} + #(V_gt xor V_est) )
             / #(V_gt | V_est)

with the "step" cost of BOP19 (``d`` the object diameter), and 1 when the union is empty.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from coordar.errors import InputError
from coordar.geometry.transforms import make_transform
from coordar.metrics._checks import check_diameter, check_pose
from coordar.metrics.render import MeshDepthRenderer
from coordar.metrics.thresholds import BOP19_VSD_DELTA_M, BOP19_VSD_TAUS
from coordar.validation import check_depth, check_intrinsics, check_positive


def depth_to_distance(depth: np.ndarray, K: np.ndarray) -> np.ndarray:
    """Z-depth (H, W) metres -> distance from the optical centre (H, W) float64; 0 stays 0."""
    depth = check_depth(depth, require_valid=False)
    K = check_intrinsics(K)
    return depth.astype(np.float64) * _ray_lengths(K, *depth.shape)


def _ray_lengths(K: np.ndarray, height: int, width: int) -> np.ndarray:
    """(H, W) length of the ray ``K^-1 [u, v, 1]`` (z = 1) through each pixel centre."""
    v, u = np.mgrid[0:height, 0:width].astype(np.float64)
    pixels = np.stack([u, v, np.ones_like(u)], axis=-1)  # (H, W, 3)
    return np.linalg.norm(pixels @ np.linalg.inv(K).T, axis=-1)  # (H, W)


def visibility_mask(dist_test: np.ndarray, dist_model: np.ndarray, delta: float) -> np.ndarray:
    """BOP19 visibility of a rendered model: (H, W) bool.

    Visible where the model is rendered (``dist_model > 0``) and either not more than ``delta``
    metres behind the test surface or the test depth is missing (0). Both maps are (H, W)
    distances in metres, 0 = none.
    """
    dist_test, dist_model = np.asarray(dist_test), np.asarray(dist_model)
    if dist_test.shape != dist_model.shape:
        raise InputError(
            f"dist_model: shape {dist_model.shape} does not match dist_test {dist_test.shape}")
    delta = check_positive(delta, "delta")
    return (dist_model > 0) & ((dist_model - dist_test <= delta) | (dist_test == 0))


def vsd(R_est, t_est, R_gt, t_gt, depth_test: np.ndarray, K: np.ndarray, mesh: Any,
        diameter: float, taus: np.ndarray = BOP19_VSD_TAUS, delta: float = BOP19_VSD_DELTA_M,
        cost: str = "step") -> np.ndarray:
    """VSD errors of one estimate, one per misalignment tolerance ``tau``.

    Args:
        R_est, t_est, R_gt, t_gt: poses (3x3 rotations, 3-vectors in metres), object -> camera.
        depth_test: (H, W) test-image z-depth in metres, 0 = missing; sets the render size.
        K: 3x3 intrinsics in pixels of the test image.
        mesh: the object model in metres, object frame: an Open3D ``TriangleMesh``, a
            ``(vertices, triangles)`` pair, or a :class:`MeshDepthRenderer` (reused as is).
        diameter: object diameter in metres; errors are normalised by it (BOP19).
        taus: (T,) misalignment tolerances as fractions of the diameter (BOP19: 0.05..0.5).
        delta: visibility tolerance in metres (BOP19: 0.015).
        cost: ``"step"`` (BOP19) or ``"tlinear"`` (``min(1, |dD| / (tau d))``).

    Returns:
        (T,) float64 VSD errors in [0, 1]; 1 everywhere when neither pose is visible.
    """
    R_est, t_est = check_pose(R_est, t_est, "est")
    R_gt, t_gt = check_pose(R_gt, t_gt, "gt")
    depth_test = check_depth(depth_test, "depth_test")
    K = check_intrinsics(K)
    diameter = check_diameter(diameter)
    taus = np.asarray(taus, dtype=np.float64)
    if taus.ndim != 1 or taus.size == 0 or not np.all(np.isfinite(taus)) or np.any(taus <= 0):
        raise InputError(f"taus: expected a non-empty 1-D array of positive fractions, got {taus}")
    delta = check_positive(delta, "delta")
    if cost not in ("step", "tlinear"):
        raise InputError(f"cost: expected 'step' or 'tlinear', got {cost!r}")

    renderer = MeshDepthRenderer.from_mesh(mesh)
    height, width = depth_test.shape
    depth_est = renderer.render(make_transform(R_est, t_est), K, width, height)
    depth_gt = renderer.render(make_transform(R_gt, t_gt), K, width, height)

    # The renderings are not checked like sensor depth: a far-off estimate is a valid input.
    ray_length = _ray_lengths(K, height, width)  # (H, W)
    dist_test = depth_test.astype(np.float64) * ray_length
    dist_est = depth_est.astype(np.float64) * ray_length
    dist_gt = depth_gt.astype(np.float64) * ray_length
    visib_gt = visibility_mask(dist_test, dist_gt, delta)
    visib_est = visibility_mask(dist_test, dist_est, delta) | (visib_gt & (dist_est > 0))

    inter = visib_gt & visib_est
    union_count = int((visib_gt | visib_est).sum())
    if union_count == 0:
        return np.ones(len(taus))
    only_one_count = union_count - int(inter.sum())  # pixels visible in exactly one of them
    dists = np.abs(dist_gt[inter] - dist_est[inter]) / diameter  # (I,) in diameters
    errors = np.empty(len(taus))
    for k, tau in enumerate(taus):
        if cost == "step":
            costs = (dists >= tau).astype(np.float64)
        else:
            costs = np.minimum(1.0, dists / tau)
        errors[k] = (costs.sum() + only_one_count) / union_count
    return errors
