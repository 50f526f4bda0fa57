"""Point-based pose errors: ADD, ADD-S, ADD(-S), MSSD, MSPD.

Every function takes the estimated and ground-truth poses as ``(R_est, t_est, R_gt, t_gt)`` (the
BOP toolkit's signature): ``R`` a 3x3 rotation, ``t`` a 3-vector in metres, mapping object-frame
points into the camera frame, ``p_cam = R @ p_obj + t`` (the blocks of ``T_cam_obj``). Model
points are (N, 3) in the object frame, in metres. Definitions follow Hinterstoisser et al. (ACCV
2012) for ADD/ADD-S and Hodan et al. (BOP, ECCV 2018 / BOP19) for MSSD/MSPD.

Inputs are checked: rotations must be proper (orthonormal, det +1), everything finite; model
points spanning more than 10 m, or a ground-truth translation beyond 20 m, read as millimetres
and are refused. An estimate may be arbitrarily wrong (that is what the errors measure).
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.spatial import cKDTree

from coordar.errors import InputError
from coordar.metrics._checks import check_model_points, check_pose, check_symmetries
from coordar.validation import check_intrinsics


def _transform(R: np.ndarray, t: np.ndarray, points: np.ndarray) -> np.ndarray:
    """``R @ p + t`` for every row of ``points`` (N, 3); returns (N, 3). No checks (internal)."""
    return points @ R.T + t


def add(R_est, t_est, R_gt, t_gt, model_points) -> float:
    """ADD: mean distance in metres between model points under the two poses.

    ``mean_i || (R_est x_i + t_est) - (R_gt x_i + t_gt) ||`` over the (N, 3) model points.
    """
    R_est, t_est = check_pose(R_est, t_est, "est")
    R_gt, t_gt = check_pose(R_gt, t_gt, "gt")
    pts = check_model_points(model_points)
    diff = _transform(R_est, t_est, pts) - _transform(R_gt, t_gt, pts)  # (N, 3)
    return float(np.linalg.norm(diff, axis=1).mean())


def adds(R_est, t_est, R_gt, t_gt, model_points) -> float:
    """ADD-S (ADI): mean nearest-neighbour distance in metres, for symmetric objects.

    ``mean_i min_j || (R_gt x_i + t_gt) - (R_est x_j + t_est) ||``: each ground-truth-posed point
    is matched to its closest estimate-posed point (KD-tree, exact nearest neighbour).
    """
    R_est, t_est = check_pose(R_est, t_est, "est")
    R_gt, t_gt = check_pose(R_gt, t_gt, "gt")
    pts = check_model_points(model_points)
    tree = cKDTree(_transform(R_est, t_est, pts))
    dists, _ = tree.query(_transform(R_gt, t_gt, pts), k=1)  # (N,)
    return float(dists.mean())


def add_or_adds(R_est, t_est, R_gt, t_gt, model_points, symmetric: bool) -> float:
    """ADD(-S): ADD-S when the object is flagged ``symmetric``, ADD otherwise (metres)."""
    if not isinstance(symmetric, (bool, np.bool_)):
        raise InputError(f"symmetric: expected a bool, got {type(symmetric).__name__}")
    fn = adds if symmetric else add
    return fn(R_est, t_est, R_gt, t_gt, model_points)


def mssd(R_est, t_est, R_gt, t_gt, model_points, symmetries: Sequence[np.ndarray] | None = None
         ) -> float:
    """MSSD: maximum symmetry-aware surface distance in metres (BOP19).

    ``min_S max_i || (R_est x_i + t_est) - T_gt S x_i ||`` over the symmetry transforms ``S``.

    Args:
        model_points: (N, 3) object-frame points in metres (BOP uses the mesh vertices).
        symmetries: 4x4 object-frame transforms ``S`` that leave the object unchanged (so that
            ``T_gt @ S`` is an equally correct pose); ``None`` = identity only.
    """
    R_est, t_est = check_pose(R_est, t_est, "est")
    R_gt, t_gt = check_pose(R_gt, t_gt, "gt")
    pts = check_model_points(model_points)
    pts_est = _transform(R_est, t_est, pts)
    errors = []
    for S in check_symmetries(symmetries):
        pts_gt = _transform(R_gt @ S[:3, :3], R_gt @ S[:3, 3] + t_gt, pts)
        errors.append(np.linalg.norm(pts_est - pts_gt, axis=1).max())
    return float(min(errors))


def _project(K: np.ndarray, points_cam: np.ndarray) -> np.ndarray:
    """Pinhole projection (N, 3) camera-frame metres -> (N, 2) pixels. No checks (internal)."""
    uvw = points_cam @ K.T
    return uvw[:, :2] / uvw[:, 2:3]


def mspd(R_est, t_est, R_gt, t_gt, K, model_points,
         symmetries: Sequence[np.ndarray] | None = None) -> float:
    """MSPD: maximum symmetry-aware projection distance in pixels (BOP19).

    ``min_S max_i || proj(R_est x_i + t_est) - proj(T_gt S x_i) ||`` with the pinhole ``K``.
    An estimate that puts any model point at or behind the camera plane (z <= 0) cannot be
    projected and scores ``inf`` (it fails every threshold); the ground truth must lie in front.

    Args:
        K: 3x3 intrinsics in pixels.
        model_points: (N, 3) object-frame points in metres.
        symmetries: as in :func:`mssd`.
    """
    R_est, t_est = check_pose(R_est, t_est, "est")
    R_gt, t_gt = check_pose(R_gt, t_gt, "gt")
    K = check_intrinsics(K)
    pts = check_model_points(model_points)
    pts_est = _transform(R_est, t_est, pts)
    if np.any(pts_est[:, 2] <= 0):
        return float("inf")
    uv_est = _project(K, pts_est)
    errors = []
    for S in check_symmetries(symmetries):
        pts_gt = _transform(R_gt @ S[:3, :3], R_gt @ S[:3, 3] + t_gt, pts)
        if np.any(pts_gt[:, 2] <= 0):
            raise InputError("R_gt, t_gt: put model points at or behind the camera (z <= 0)")
        errors.append(np.linalg.norm(uv_est - _project(K, pts_gt), axis=1).max())
    return float(min(errors))
