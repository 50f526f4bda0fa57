"""A tiny BOP dataset written by our own writer from analytic renders (no simulator)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import open3d as o3d

from coordar.bop.writer import BopInstance, BopWriter
from coordar.geometry.transforms import invert, make_transform
from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view

#: object id of the L-shaped object (not 1: ids need not be contiguous)
OBJ_ID = 5
#: a box with three different sides: three half-turn symmetries
BOX_ID = 2


@dataclass
class Written:
    """What went into the dataset, to compare with what comes out."""

    root: str
    poses: dict          # (scene_id, im_id) -> T_cam_model
    K: np.ndarray
    T_world_cam: dict    # (scene_id, im_id) -> 4x4
    depth: dict          # (scene_id, im_id) -> HxW metres
    rgb: dict
    mask: dict           # (scene_id, im_id) -> full mask
    mask_visib: dict
    vertices: np.ndarray
    faces: np.ndarray


def box_mesh() -> tuple[np.ndarray, np.ndarray]:
    box = o3d.geometry.TriangleMesh.create_box(0.08, 0.05, 0.02)
    box.translate((-0.04, -0.025, -0.01))
    return np.asarray(box.vertices), np.asarray(box.triangles)


def write_tiny(root: str, scenes: int = 2, images: int = 3, depth_scale: float = 0.1
               ) -> Written:
    mesh = asymmetric_object()
    vertices, faces = np.asarray(mesh.vertices), np.asarray(mesh.triangles)
    K = np.array([[210.0, 0, 79.5], [0, 205.0, 59.5], [0, 0, 1]])
    out = Written(root, {}, K, {}, {}, {}, {}, {}, vertices, faces)
    T_world_obj = make_transform(np.eye(3), [0.1, -0.05, 0.02])
    with BopWriter(root, split="test", depth_scale=depth_scale) as w:
        w.add_model(OBJ_ID, vertices, faces)
        bv, bf = box_mesh()
        from coordar.bop.models_info import find_discrete_symmetries
        w.add_model(BOX_ID, bv, bf, find_discrete_symmetries(bv, bf))
        for s in range(1, scenes + 1):
            for i in range(images):
                T_cam_obj = camera_pose_on_sphere(60.0 * i + 25.0 * s, 30 + 10 * i, 0.45)
                view = render_view(mesh, T_cam_obj, K, shape=(120, 160))
                visib = view.mask.copy()
                visib[:, :70] = False  # an occluder over the left of the image
                T_world_cam = T_world_obj @ invert(T_cam_obj)
                w.add_image(s, i, view.rgb, view.depth, K,
                            [BopInstance(OBJ_ID, T_cam_obj, view.mask, visib)],
                            T_world_cam=T_world_cam)
                key = (s, i)
                out.poses[key], out.T_world_cam[key] = T_cam_obj, T_world_cam
                out.depth[key], out.rgb[key] = view.depth, view.rgb
                out.mask[key], out.mask_visib[key] = view.mask, visib
    return out
