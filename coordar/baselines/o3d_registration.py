"""The classical peer: Open3D point-cloud registration between reference and query views.

Voxel downsampling and FPFH features scaled to the object diameter, RANSAC feature matching,
point-to-plane ICP refinement; with several references, the hypothesis with the best ICP fitness.

Parameters (all relative to the diameter ``d`` estimated from the reference view, so the method
is scale-free like the estimator): voxel ``d / 25``, normal radius 2 voxels, FPFH radius
5 voxels (max 100 neighbours), RANSAC correspondence distance 1.5 voxels with edge-length (0.9)
and distance checkers, 100,000 iterations at confidence 0.999, ICP distance 1 voxel (30 its).

Open3D's RANSAC runs its iterations on a thread pool whose split varies from run to run, so with
several threads the same inputs and seed can give different registrations (two benchmark runs
on identical cases read 59 and 61). ``threads`` (default 1) pins Open3D to that many threads for
the call and restores the previous setting afterwards. On the 2-core build machine that made
120 development-set registrations repeat exactly, and costs time: the benchmark's 62 -> 88 ms
per single-reference query, 476 -> 687 ms with eight references. ``threads=None`` gives the
speed back and the repeatability up.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from coordar.errors import EstimationError
from coordar.geometry.camera import backproject
from coordar.geometry.roc import estimate_diameter
from coordar.geometry.transforms import invert
from coordar.selection import select
from coordar.selection.margin import selection_margin
from coordar.selection.surface import fused_reference_cloud
from coordar.types import Hypothesis, PoseEstimate, RGBDView


@dataclass(frozen=True)
class O3DRegistrationConfig:
    voxel_fraction: float = 1.0 / 25.0
    normal_radius_voxels: float = 2.0
    feature_radius_voxels: float = 5.0
    ransac_distance_voxels: float = 1.5
    ransac_iterations: int = 100_000
    ransac_confidence: float = 0.999
    icp_distance_voxels: float = 1.0
    icp_iterations: int = 30
    seed: int = 0
    threads: int | None = 1  # None: Open3D's own thread count (faster on many cores, not repeatable)


def _prepare(points: np.ndarray, voxel: float, cfg: O3DRegistrationConfig):
    import open3d as o3d

    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(points))
    down = pcd.voxel_down_sample(voxel)
    down.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(
        radius=cfg.normal_radius_voxels * voxel, max_nn=30))
    fpfh = o3d.pipelines.registration.compute_fpfh_feature(
        down, o3d.geometry.KDTreeSearchParamHybrid(
            radius=cfg.feature_radius_voxels * voxel, max_nn=100))
    return down, fpfh


def register_points(points_query: np.ndarray, points_ref: np.ndarray, diameter: float,
                    cfg: O3DRegistrationConfig = O3DRegistrationConfig()
                    ) -> tuple[np.ndarray, float]:
    """``T_ref_query`` (4x4) aligning the query cloud onto the reference cloud, and ICP fitness.

    Args:
        points_query: (N, 3) query-camera points (m). points_ref: (M, 3) reference-camera points.
        diameter: object diameter estimate (m) that scales every radius.
    """
    import open3d as o3d

    if cfg.threads is None:
        return _register(points_query, points_ref, diameter, cfg)
    previous = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(cfg.threads)
    try:
        return _register(points_query, points_ref, diameter, cfg)
    finally:
        o3d.utility.set_max_threads(previous)


def _register(points_query: np.ndarray, points_ref: np.ndarray, diameter: float,
              cfg: O3DRegistrationConfig) -> tuple[np.ndarray, float]:
    import open3d as o3d

    reg = o3d.pipelines.registration
    o3d.utility.random.seed(cfg.seed)
    voxel = cfg.voxel_fraction * diameter
    q_down, q_fpfh = _prepare(points_query, voxel, cfg)
    r_down, r_fpfh = _prepare(points_ref, voxel, cfg)
    if len(q_down.points) < 3 or len(r_down.points) < 3:
        raise EstimationError("o3d: fewer than 3 points after voxel downsampling")
    dist = cfg.ransac_distance_voxels * voxel
    coarse = reg.registration_ransac_based_on_feature_matching(
        q_down, r_down, q_fpfh, r_fpfh, True, dist,
        reg.TransformationEstimationPointToPoint(False), 3,
        [reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
         reg.CorrespondenceCheckerBasedOnDistance(dist)],
        reg.RANSACConvergenceCriteria(cfg.ransac_iterations, cfg.ransac_confidence))
    fine = reg.registration_icp(
        q_down, r_down, cfg.icp_distance_voxels * voxel, coarse.transformation,
        reg.TransformationEstimationPointToPlane(),
        reg.ICPConvergenceCriteria(max_iteration=cfg.icp_iterations))
    return np.asarray(fine.transformation).copy(), float(fine.fitness)


class O3DRegistration:
    """Open3D FPFH + RANSAC + ICP pose estimator with the same call as ``PoseEstimator``."""

    def __init__(self, config: O3DRegistrationConfig = O3DRegistrationConfig()):
        self.config = config

    def estimate(self, query: RGBDView, references: RGBDView | list[RGBDView],
                 selector: str = "fitness") -> PoseEstimate:
        """Pose of the object in the query camera from one or several posed references.

        ``selector`` is ``fitness`` (the classical choice: best ICP fitness) or any selector of
        :mod:`coordar.selection`.
        """
        refs = [references] if isinstance(references, RGBDView) else list(references)
        if not refs:
            raise EstimationError("references: need at least one reference view")
        t0 = time.perf_counter()
        points_q, _ = backproject(query.depth, query.K, query.mask)
        hypotheses, fitnesses, skipped = [], [], {}
        for i, ref in enumerate(refs):
            if ref.T_cam_obj is None:
                skipped[i] = "reference has no T_cam_obj"
                continue
            points_r, _ = backproject(ref.depth, ref.K, ref.mask)
            diameter = estimate_diameter(ref.depth, ref.mask, ref.K)
            try:
                T_ref_query, fitness = register_points(points_q, points_r, diameter, self.config)
            except EstimationError as exc:
                skipped[i] = str(exc)
                continue
            T_query_obj = invert(T_ref_query) @ ref.T_cam_obj
            hypotheses.append(Hypothesis(T_cam_obj=T_query_obj, reference_index=i,
                                         inlier_ratio=fitness, token_confidence=float("nan"),
                                         score=fitness))
            fitnesses.append(fitness)
        if not hypotheses:
            raise EstimationError(f"o3d: no reference gave a hypothesis: {skipped}")
        used = [refs[h.reference_index] for h in hypotheses]
        if selector == "fitness" or len(hypotheses) == 1:
            index = int(np.argmax(fitnesses))
        else:
            index = select(hypotheses, query, used, selector)
        best = hypotheses[index]
        margin = selection_margin(
            hypotheses, index, fused_reference_cloud(used),
            estimate_diameter(query.depth, query.mask, query.K))
        return PoseEstimate(
            T_cam_obj=best.T_cam_obj, reference_index=best.reference_index,
            confidence=float(best.inlier_ratio), inlier_ratio=float(best.inlier_ratio),
            margin=margin,
            timing_ms={"total": (time.perf_counter() - t0) * 1e3}, hypotheses=hypotheses,
            skipped=skipped)
