"""sim_scenes: PyBullet worlds for data and demos (headless DIRECT mode; knows nothing of the
network).

Object library (:mod:`sim_scenes.objects`)::

    from sim_scenes import library, load_model_points
    train = library("train")          # random_urdfs, folders not ending in 0, procedural textures
    test = library("test")            # folders ending in 0, named objects, uniform-colour variants
    shapes = library("procedural:train")   # 2000 seeded procedural objects (200 in :test)
    mine = library("/path/to/meshes", millimetres=True)   # OBJ/STL/URDF; bad files in .skipped
    pts = load_model_points(test[0], n=2048)              # (n, 3) object frame, metres

Scene API (for graspkit and examples)::

    from sim_scenes import build_scene, camera_intrinsics, orbit_pose
    scene = build_scene(test[0], seed=0, distractors=test.objects)   # settled, cluttered
    K = camera_intrinsics(640, 480, fov_y_deg=45.0)                  # exact for the renderer
    T_world_cam = orbit_pose(scene.target_center(), 0.6, azimuth=0.3, elevation=0.8)
    view = scene.view(T_world_cam, K, 640, 480)   # RGBDView: rgb, z-depth, target mask, K,
                                                  # T_cam_obj, T_world_cam
    scene.client            # the PyBullet physics client id (pass physicsClientId=...)
    scene.target.body_id    # target body; scene.distractors[i].body_id; scene.table_id
    scene.object_pose(scene.target)   # T_world_obj from the physics state
    scene.close()

The table top is the world plane z = 0; world z points up. ``T_cam_obj`` always refers to the
object (mesh) frame of the :class:`ObjectRecord`, not PyBullet's inertial frame.

Registration station (:mod:`sim_scenes.station`): ``capture_references(record, k=8)`` gives k
reference views of the object alone, spread over the upper hemisphere, with known poses.

Pair datasets (:mod:`sim_scenes.pairs`, written through :mod:`coordar.data.pairs`):
``coordar generate --objects {train,test,procedural:train,procedural:test,A+B,PATH} --pairs N
--seed S --out DIR``.

Depth noise (:mod:`sim_scenes.noise`): ``DepthNoise().apply(depth, rng)``.
"""

from __future__ import annotations

from sim_scenes.camera import Light, orbit_pose, render
from sim_scenes.objects import ObjectRecord, library, load_model_points, model_vertices
from sim_scenes.scene import SceneConfig, TabletopScene, build_scene

__all__ = [
    "Light", "ObjectRecord", "SceneConfig", "TabletopScene", "build_scene", "camera_intrinsics",
    "library", "load_model_points", "model_vertices", "orbit_pose", "render",
]


def camera_intrinsics(width: int, height: int, fov_y_deg: float):
    """3x3 intrinsics of a ``width`` x ``height`` camera with vertical field of view
    ``fov_y_deg``; principal point ((W - 1) / 2, (H - 1) / 2), which :func:`render` honours
    exactly."""
    from coordar.geometry.camera import intrinsics_from_fov
    return intrinsics_from_fov(width, height, fov_y_deg)
