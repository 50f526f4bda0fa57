"""Point-to-plane ICP refinement through Open3D."""

from __future__ import annotations

import numpy as np

from coordar.validation import check_points, check_positive, check_transform


def icp_refine(src: np.ndarray, dst: np.ndarray, T_dst_src_init: np.ndarray, diameter: float,
               max_distance_fraction: float = 0.05, iterations: int = 30
               ) -> tuple[np.ndarray, float, float]:
    """Refine ``T_dst_src`` by point-to-plane ICP of the cloud ``src`` onto ``dst``.

    Args:
        src: (N, 3) source points (metres), e.g. the query's back-projected points.
        dst: (M, 3) target points (metres), e.g. the reference points.
        T_dst_src_init: 4x4 starting transform.
        diameter: object diameter (metres); correspondence distance = fraction x diameter.
        max_distance_fraction: correspondence cut-off as a fraction of the diameter.
        iterations: maximum ICP iterations.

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
    radius = 0.1 * diameter
    pcd_dst.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=30))
    result = o3d.pipelines.registration.registration_icp(
        pcd_src, pcd_dst, max_distance_fraction * diameter, T_init,
        o3d.pipelines.registration.TransformationEstimationPointToPlane(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=iterations),
    )
    return np.asarray(result.transformation).copy(), float(result.fitness), float(result.inlier_rmse)
