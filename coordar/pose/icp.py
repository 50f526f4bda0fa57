"""Point-to-plane ICP refinement through Open3D."""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError
from coordar.validation import check_points, check_positive, check_transform


def surface_normals(points: np.ndarray, diameter: float) -> np.ndarray:
    """(M, 3) unit normals of a point cloud (M, 3) in metres, each fitted to the neighbours
    within 0.1 x ``diameter`` (at most 30), unoriented (point-to-plane ICP ignores the sign).

    Normals turn with their points, so the normals of a cloud in one frame serve for every
    frame it is moved into (``R @ n``): callers that register onto the same cloud many times
    estimate them once.
    """
    import open3d as o3d

    points = check_points(points, "points", min_count=3)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
        radius=0.1 * check_positive(diameter, "diameter"), max_nn=30))
    return np.asarray(pcd.normals).copy()


def icp_refine(src: np.ndarray, dst: np.ndarray, T_dst_src_init: np.ndarray, diameter: float,
               max_distance_fraction: float = 0.05, iterations: int = 30,
               dst_normals: np.ndarray | None = None) -> tuple[np.ndarray, float, float]:
    """Refine ``T_dst_src`` by point-to-plane ICP of the cloud ``src`` onto ``dst``.

    Args:
        src: (N, 3) source points (metres), e.g. the query's back-projected points.
        dst: (M, 3) target points (metres), e.g. the reference points.
        T_dst_src_init: 4x4 starting transform.
        diameter: object diameter (metres); correspondence distance = fraction x diameter.
        max_distance_fraction: correspondence cut-off as a fraction of the diameter.
        iterations: maximum ICP iterations.
        dst_normals: (M, 3) normals of ``dst`` when the caller has them
            (:func:`surface_normals`); None estimates them.

    Returns:
        (T_dst_src, fitness, inlier_rmse): refined transform, Open3D's fitness in [0, 1]
        (fraction of src points with a correspondence) and RMSE of those (metres).
    """
    import open3d as o3d

    src = check_points(src, "src", min_count=3)
    dst = check_points(dst, "dst", min_count=3)
    T_init = check_transform(T_dst_src_init, "T_dst_src_init")
    diameter = check_positive(diameter, "diameter")
    pcd_src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src))
    pcd_dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(dst))
    if dst_normals is None:
        dst_normals = surface_normals(dst, diameter)
    elif np.shape(dst_normals) != dst.shape:
        raise InputError(f"dst_normals: expected shape {dst.shape}, got {np.shape(dst_normals)}")
    pcd_dst.normals = o3d.utility.Vector3dVector(np.asarray(dst_normals, np.float64))
    result = o3d.pipelines.registration.registration_icp(
        pcd_src, pcd_dst, max_distance_fraction * diameter, T_init,
        o3d.pipelines.registration.TransformationEstimationPointToPlane(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=iterations),
    )
    return np.asarray(result.transformation).copy(), float(result.fitness), float(result.inlier_rmse)
