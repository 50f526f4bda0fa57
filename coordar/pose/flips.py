"""Symmetry flips: a pose hypothesis turned half-way round the object's principal axes.

Why: most objects are nearly symmetric under a half turn about one of their principal axes (a
box, a bottle, a blob). A predicted coordinate map that is wrong on such a shape is usually
wrong in exactly that way: it fits the query's geometry with the object turned the wrong way
round (development set, single reference: of the 17 misses, 15 had ADD-S under 0.1 d and a
rotation error of 98-180 degrees). The half-turned pose, polished by ICP, puts the same
geometry in the same place with the other side facing the camera, and the colour-aware selector
(``coordar.selection``) tells the two apart by where the texture lands.

The axes go through the centroid of the references' fused surface in the object frame and are
laid out in its principal frame: only the references are known, never a model of the object.
``principal`` turns about the three principal axes alone. ``cube`` adds ten more directions of
that frame, the diagonals of a cube aligned with the principal axes (six through its edges,
four through its corners): one reference shows one side of the object, so the principal axes of
what it saw can be far from the object's own (development sets, single-reference misses: the
error's half-turn axis was 16-26 degrees from every one of them on five objects, and within
1-12 degrees of a principal axis of the full model). Every axis lies within 27.6 degrees of
one of the 13 directions (within 55 of one of the 3), close enough for ICP to finish the turn.
"""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError
from coordar.geometry.transforms import (
    axis_angle_to_matrix, invert, make_transform, rotation_angle,
)
from coordar.pose.icp import icp_refine_batch, surface_normals
from coordar.validation import check_points, check_transform


def _unit_rows(rows) -> np.ndarray:
    rows = np.asarray(rows, np.float64)
    return rows / np.linalg.norm(rows, axis=1, keepdims=True)


#: Half-turn directions in the principal frame (x, y, z = the principal axes by ascending
#: variance), one (K, 3) array of unit rows per name of ``EstimatorConfig.flip_axes``; both sets
#: begin with the three principal axes.
FLIP_AXES = {
    "principal": np.eye(3),
    "cube": _unit_rows([(1, 0, 0), (0, 1, 0), (0, 0, 1),
                        (1, 1, 0), (1, -1, 0), (1, 0, 1), (1, 0, -1), (0, 1, 1), (0, 1, -1),
                        (1, 1, 1), (1, 1, -1), (1, -1, 1), (-1, 1, 1)]),
}


#: Gauss-Newton steps of the flips' ICP. A half-turned start is still moving after the 30 steps
#: of the hypotheses' ICP; on 700 development cases (one and eight references, training and
#: procedural objects) 50 got 9 right that 30 missed and lost 3, for about 5 % more time.
FLIP_ICP_ITERATIONS = 50


def check_flip_axes(axes: str, name: str = "axes") -> str:
    """``axes`` if it names a set of :data:`FLIP_AXES`, else InputError naming ``name``."""
    if axes not in FLIP_AXES:
        raise InputError(f"{name}: unknown {axes!r}, choose one of {tuple(FLIP_AXES)}")
    return axes


def principal_flips(points_obj: np.ndarray, axes: str = "principal") -> np.ndarray:
    """Half turns about axes laid out in a point cloud's principal frame, through its centroid.

    Args:
        points_obj: (N, 3) points in the object frame (metres), N >= 3.
        axes: a name of :data:`FLIP_AXES`: ``principal`` (the three principal axes) or
            ``cube`` (those and the ten diagonals of a cube aligned with them).

    Returns:
        (K, 4, 4) transforms ``T_obj_obj'``, one per axis, the principal axes first (ascending
        variance): ``p -> R (p - c) + c`` with ``R`` the half turn about the axis and ``c``
        the centroid. K is 3 for ``principal``, 13 for ``cube``.
    """
    check_flip_axes(axes)
    points_obj = check_points(points_obj, "points_obj", min_count=3)
    center = points_obj.mean(axis=0)
    _, frame = np.linalg.eigh(np.cov((points_obj - center).T))  # columns, ascending variance
    flips = []
    for direction in FLIP_AXES[axes]:
        R = axis_angle_to_matrix(frame @ direction, np.pi)
        flips.append(make_transform(R, center - R @ center))
    return np.stack(flips)


def flipped_poses(T_cam_obj: np.ndarray, points_obj: np.ndarray, query_points_cam: np.ndarray,
                  diameter: float, normals_obj: np.ndarray | None = None,
                  flips: np.ndarray | None = None, grid=None) -> list[np.ndarray]:
    """``T_cam_obj`` turned about each axis of ``flips``, each refined by ICP.

    Args:
        T_cam_obj: 4x4 pose hypothesis of the object in the query camera, or (P, 4, 4) several.
        points_obj: (N, 3) the references' surface in the object frame (metres).
        query_points_cam: (M, 3) the query's back-projected object points (metres).
        diameter: object diameter (metres), scales the ICP correspondence distance.
        normals_obj: (N, 3) normals of ``points_obj`` (``coordar.pose.icp.surface_normals``)
            when the caller has them; None estimates them once here.
        flips: (K, 4, 4) half turns, e.g. :func:`principal_flips` of ``points_obj`` (they
            depend on the cloud alone, so callers compute them once); None takes the three
            principal ones.
        grid: the ICP's :class:`~coordar.pose.icp.NearestPointGrid` of ``points_obj`` when the
            caller has it.

    Returns:
        K 4x4 poses ``T_cam_obj @ flip`` for each flip (P * K, pose-major, for P poses), each
        refined by point-to-plane ICP of the query points onto ``points_obj``, all starts in one
        :func:`~coordar.pose.icp.icp_refine_batch` of :data:`FLIP_ICP_ITERATIONS` steps.
    """
    poses = np.asarray(T_cam_obj, np.float64)
    poses = [check_transform(T, "T_cam_obj") for T in (poses[None] if poses.ndim == 2 else poses)]
    if normals_obj is None:
        normals_obj = surface_normals(points_obj, diameter)
    flips = principal_flips(points_obj) if flips is None else flips
    starts = np.array([invert(T @ flip) for T in poses for flip in flips])  # T_obj_cam
    refined = icp_refine_batch(query_points_cam, points_obj, normals_obj, starts, diameter,
                               iterations=FLIP_ICP_ITERATIONS, grid=grid)
    return [invert(T_obj_cam) for T_obj_cam in refined]


def distinct_poses(poses: list[np.ndarray], diameter: float, min_angle_deg: float = 5.0,
                   min_shift_fraction: float = 0.02) -> list[int]:
    """Indices of the poses that differ from every earlier kept one (greedy, in order).

    Hypotheses from several views often converge to the same pose after ICP; their flips would
    too, so only one of each is flipped.

    Args:
        poses: 4x4 transforms. diameter: object diameter (metres).
        min_angle_deg, min_shift_fraction: a pose is new when its rotation differs by more than
            ``min_angle_deg`` or its translation by more than ``min_shift_fraction`` x diameter
            from each kept pose.
    """
    kept: list[int] = []
    for i, T in enumerate(poses):
        if all(np.degrees(rotation_angle(T, poses[j])) > min_angle_deg
               or np.linalg.norm(T[:3, 3] - poses[j][:3, 3]) > min_shift_fraction * diameter
               for j in kept):
            kept.append(i)
    return kept
