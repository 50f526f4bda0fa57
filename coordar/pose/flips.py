"""Symmetry flips: a pose hypothesis turned half-way round the object's principal axes.

Why: most objects are nearly symmetric under a half turn about one of their principal axes (a
box, a bottle, a blob). A predicted coordinate map that is wrong on such a shape is usually
wrong in exactly that way: it fits the query's geometry with the object turned the wrong way
round (development set, single reference: of the 17 misses, 15 had ADD-S under 0.1 d and a
rotation error of 98-180 degrees). The half-turned pose, polished by ICP, puts the same
geometry in the same place with the other side facing the camera, and the colour-aware selector
(``coordar.selection``) tells the two apart by where the texture lands.

The axes are the principal axes of the references' fused surface in the object frame, through
its centroid: only the references are known, never a model of the object.
"""

from __future__ import annotations

import numpy as np

from coordar.geometry.transforms import (
    axis_angle_to_matrix, invert, make_transform, rotation_angle,
)
from coordar.pose.icp import icp_refine, surface_normals
from coordar.validation import check_points, check_transform


def principal_flips(points_obj: np.ndarray) -> np.ndarray:
    """The three half turns about the principal axes of a point cloud, through its centroid.

    Args:
        points_obj: (N, 3) points in the object frame (metres), N >= 3.

    Returns:
        (3, 4, 4) transforms ``T_obj_obj'``, one per principal axis (ascending variance):
        ``p -> R (p - c) + c`` with ``R`` the half turn about the axis and ``c`` the centroid.
    """
    points_obj = check_points(points_obj, "points_obj", min_count=3)
    center = points_obj.mean(axis=0)
    _, axes = np.linalg.eigh(np.cov((points_obj - center).T))  # columns, ascending variance
    flips = []
    for k in range(3):
        R = axis_angle_to_matrix(axes[:, k], np.pi)
        flips.append(make_transform(R, center - R @ center))
    return np.stack(flips)


def flipped_poses(T_cam_obj: np.ndarray, points_obj: np.ndarray, query_points_cam: np.ndarray,
                  diameter: float, normals_obj: np.ndarray | None = None,
                  flips: np.ndarray | None = None) -> list[np.ndarray]:
    """``T_cam_obj`` turned about each principal axis of ``points_obj``, each refined by ICP.

    Args:
        T_cam_obj: 4x4 pose hypothesis of the object in the query camera.
        points_obj: (N, 3) the references' surface in the object frame (metres).
        query_points_cam: (M, 3) the query's back-projected object points (metres).
        diameter: object diameter (metres), scales the ICP correspondence distance.
        normals_obj: (N, 3) normals of ``points_obj`` (``coordar.pose.icp.surface_normals``)
            when the caller has them; None estimates them once here.
        flips: the (3, 4, 4) :func:`principal_flips` of ``points_obj`` when the caller has them
            (they depend on the cloud alone); None computes them here.

    Returns:
        Three 4x4 poses ``T_cam_obj``: ``T_cam_obj @ flip`` for each of
        :func:`principal_flips`, then point-to-plane ICP of the query points onto ``points_obj``.
    """
    T_cam_obj = check_transform(T_cam_obj, "T_cam_obj")
    if normals_obj is None:
        normals_obj = surface_normals(points_obj, diameter)
    out = []
    for flip in principal_flips(points_obj) if flips is None else flips:
        T_obj_cam, _, _ = icp_refine(query_points_cam, points_obj, invert(T_cam_obj @ flip),
                                     diameter, dst_normals=normals_obj)
        out.append(invert(T_obj_cam))
    return out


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
