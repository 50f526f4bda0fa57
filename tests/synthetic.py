"""Tiny known-good fixtures made by our own code: analytic meshes rendered by Open3D raycasting."""

from __future__ import annotations

import numpy as np
import open3d as o3d

from coordar.geometry.transforms import invert, look_at
from coordar.types import RGBDView


def asymmetric_object() -> o3d.geometry.TriangleMesh:
    """Three boxes of different sizes glued into an L with a knob (no symmetry), ~12 cm."""
    parts = [((0.10, 0.04, 0.04), (-0.05, -0.02, -0.02)),
             ((0.04, 0.08, 0.04), (-0.05, 0.02, -0.02)),
             ((0.03, 0.03, 0.05), (0.02, -0.015, 0.02))]
    mesh = o3d.geometry.TriangleMesh()
    for size, origin in parts:
        box = o3d.geometry.TriangleMesh.create_box(*size)
        box.translate(origin)
        mesh += box
    return mesh


def box_with_back_knob() -> o3d.geometry.TriangleMesh:
    """A 10 x 6 x 6 cm box centred on the origin (it maps onto itself under a half turn about
    x) with a 2 cm knob off-centre on its -x face: seen head-on from +x the knob is hidden, so
    the pose and its half turn about x look alike from there and differ from behind."""
    box = o3d.geometry.TriangleMesh.create_box(0.10, 0.06, 0.06)
    box.translate((-0.05, -0.03, -0.03))
    knob = o3d.geometry.TriangleMesh.create_box(0.02, 0.02, 0.02)
    knob.translate((-0.07, 0.005, 0.005))
    return box + knob


def render_view(mesh: o3d.geometry.TriangleMesh, T_cam_obj: np.ndarray,
                K: np.ndarray | None = None, shape: tuple[int, int] = (120, 160),
                seed: int = 0, texture=None) -> RGBDView:
    """Render z-depth and mask of ``mesh`` at ``T_cam_obj``; RGB colours encode the normal, or
    come from ``texture``: (N, 3) object-frame points -> (N, 3) uint8 colours."""
    H, W = shape
    if K is None:
        K = np.array([[200.0, 0, (W - 1) / 2], [0, 200.0, (H - 1) / 2], [0, 0, 1]])
    scene = o3d.t.geometry.RaycastingScene()
    m = o3d.t.geometry.TriangleMesh.from_legacy(mesh)
    scene.add_triangles(m)
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    dirs_cam = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    T_obj_cam = invert(T_cam_obj)
    origin = np.broadcast_to(T_obj_cam[:3, 3], dirs_cam.shape)
    dirs_obj = dirs_cam @ T_obj_cam[:3, :3].T
    rays = np.concatenate([origin, dirs_obj], -1).reshape(-1, 6).astype(np.float32)
    hit = scene.cast_rays(o3d.core.Tensor(rays))
    t = hit["t_hit"].numpy().reshape(H, W)
    normals = hit["primitive_normals"].numpy().reshape(H, W, 3)
    mask = np.isfinite(t)
    depth = np.where(mask, t, 0.0).astype(np.float32)  # ray parameter on unit-z rays = z-depth
    rgb = np.where(mask[..., None], (normals * 100 + 128).clip(0, 255), 40).astype(np.uint8)
    if texture is not None:
        points_obj = (origin + np.where(mask, t, 0.0)[..., None] * dirs_obj)[mask]  # (N, 3)
        rgb[mask] = texture(points_obj)
    return RGBDView(rgb=rgb, depth=depth, mask=mask, K=K, T_cam_obj=T_cam_obj)


def camera_pose_on_sphere(azimuth_deg: float, elevation_deg: float, distance: float = 0.5
                          ) -> np.ndarray:
    """``T_cam_obj`` of a camera on a sphere around the object origin, looking at it."""
    az, el = np.deg2rad(azimuth_deg), np.deg2rad(elevation_deg)
    eye = distance * np.array([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)])
    return invert(look_at(eye, np.zeros(3), up=[0, 0, 1]))
