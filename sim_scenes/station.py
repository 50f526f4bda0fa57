"""The registration station: K reference views of one object alone on a plain surface.

The object settles by physics on a plain, untextured grey surface under neutral light; the
cameras spread over the upper hemisphere (a Fibonacci spiral in azimuth and elevation between
``elevation_deg`` limits) at a distance that makes the object fill about ``fill`` of the image
height. Each view is a full-frame :class:`~coordar.types.RGBDView` with its known ``T_cam_obj``
and ``T_world_cam``, ready to serve as a reference for the estimator.
"""

from __future__ import annotations

import numpy as np

from coordar.geometry.camera import intrinsics_from_fov
from coordar.geometry.transforms import random_rotation, transform_points
from coordar.types import RGBDView
from sim_scenes.camera import Light, orbit_pose
from sim_scenes.noise import DepthNoise
from sim_scenes.objects import ObjectRecord
from sim_scenes.scene import SceneConfig, TabletopScene, _visual_data


def hemisphere_viewpoints(k: int, elevation_deg: tuple[float, float] = (20.0, 70.0),
                          azimuth_offset: float = 0.0) -> list[tuple[float, float]]:
    """``k`` (azimuth, elevation) pairs in radians spread evenly over a band of the upper
    hemisphere (golden-angle spiral, equal area per view)."""
    if k < 1:
        raise ValueError(f"k: must be >= 1, got {k}")
    lo, hi = np.sin(np.deg2rad(elevation_deg[0])), np.sin(np.deg2rad(elevation_deg[1]))
    golden = np.pi * (3.0 - np.sqrt(5.0))
    out = []
    for i in range(k):
        s = lo + (hi - lo) * (i + 0.5) / k  # uniform in sin(elevation) = uniform area
        out.append(((azimuth_offset + i * golden) % (2 * np.pi), float(np.arcsin(s))))
    return out


def capture_references(record: ObjectRecord, k: int = 8, seed: int = 0, width: int = 640,
                       height: int = 480, fov_y_deg: float = 45.0,
                       elevation_deg: tuple[float, float] = (20.0, 70.0), fill: float = 0.45,
                       noise: DepthNoise | None = None, client: int | None = None,
                       resting_poses: int = 1) -> list[RGBDView]:
    """``k`` reference views of ``record`` alone at the registration station.

    Args:
        record: the object. k: number of views. seed: resting pose and azimuth offset.
        width, height, fov_y_deg: the camera (intrinsics ``intrinsics_from_fov``, exact).
        elevation_deg: elevation band of the viewpoints (degrees).
        fill: object diameter / image height at the camera distance.
        noise: optional depth noise model.
        client: an existing PyBullet client to use (default a private one).
        resting_poses: the views split over this many resting poses of the object (at most
            ``k``), the object dropped anew for each (pose ``s`` seeded ``seed + 7919 s``; the
            first ``k % resting_poses`` get one view more), as when an object is turned over
            and registered again: the side it rested on in one pose can be seen in another.
            Every view carries its own ``T_cam_obj``, so they serve together as references.

    Returns:
        k views (rgb, z-depth, visible mask, K, T_cam_obj, T_world_cam).
    """
    if resting_poses < 1:
        raise ValueError(f"resting_poses: must be >= 1, got {resting_poses}")
    poses = min(resting_poses, k)
    if poses > 1:
        views: list[RGBDView] = []
        for s in range(poses):
            views += capture_references(
                record, k=k // poses + (1 if s < k % poses else 0), seed=seed + 7919 * s,
                width=width, height=height, fov_y_deg=fov_y_deg, elevation_deg=elevation_deg,
                fill=fill, noise=noise, client=client)
        return views
    rng = np.random.default_rng(seed)
    K = intrinsics_from_fov(width, height, fov_y_deg)
    distance = record.diameter_m * K[1, 1] / (fill * height)
    scene = TabletopScene(SceneConfig(distractors=(0, 0)), client=client)
    try:
        scene.reset()
        _plain_surface(scene)
        R = random_rotation(rng)
        scene.target = scene.spawn(record, scene._drop_pose(record, R, np.zeros(2), rng))
        scene.settle()
        scene.light = Light(direction=(0.2, 0.3, 1.0), ambient=0.65, diffuse=0.35,
                            specular=0.05, shadow=False)
        scene.background_seed = 0
        T_world_obj = scene.object_pose(scene.target)
        center = transform_points(T_world_obj, _visual_data(record, 128).centroid[None])[0]
        views = []
        for az, el in hemisphere_viewpoints(k, elevation_deg, rng.uniform(0, 2 * np.pi)):
            view = scene.view(orbit_pose(center, distance, az, el), K, width, height)
            if noise is not None:
                view = RGBDView(view.rgb, noise.apply(view.depth, rng), view.mask, view.K,
                                view.T_cam_obj, view.T_world_cam)
            views.append(view)
        return views
    finally:
        scene.close()


def _plain_surface(scene: TabletopScene) -> int:
    import pybullet as p

    col = p.createCollisionShape(p.GEOM_BOX, halfExtents=[1, 1, 0.02],
                                 physicsClientId=scene.client)
    vis = p.createVisualShape(p.GEOM_BOX, halfExtents=[1, 1, 0.02], rgbaColor=[0.55, 0.55, 0.55, 1],
                              physicsClientId=scene.client)
    scene.table_id = p.createMultiBody(0, col, vis, basePosition=[0, 0, -0.02],
                                       physicsClientId=scene.client)
    return scene.table_id
