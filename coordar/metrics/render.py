"""Depth rendering of a triangle mesh by Open3D raycasting (CPU, no display needed).

Used by VSD and reusable elsewhere (e.g. the multi-reference selector). The output is a z-depth
map in the OpenCV camera convention (x right, y down, z forward), in metres, 0 where no surface is
hit. Pixel ``(u, v)`` is sampled at its centre, which sits at integer coordinates as in
:mod:`coordar.geometry.camera`, so a rendered depth back-projects exactly with ``backproject``.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import open3d as o3d

from coordar.errors import InputError
from coordar.metrics._checks import check_image_size
from coordar.validation import check_intrinsics, check_points, check_transform


def mesh_arrays(mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (N, 3) float64 metres and triangles (M, 3) int64 of a mesh.

    Args:
        mesh: an ``open3d.geometry.TriangleMesh``, an ``open3d.t.geometry.TriangleMesh`` or a
            ``(vertices, triangles)`` pair of arrays.
    """
    if isinstance(mesh, o3d.geometry.TriangleMesh):
        return np.asarray(mesh.vertices, dtype=np.float64), np.asarray(mesh.triangles)
    if isinstance(mesh, o3d.t.geometry.TriangleMesh):
        return (mesh.vertex.positions.numpy().astype(np.float64),
                mesh.triangle.indices.numpy())
    if isinstance(mesh, (tuple, list)) and len(mesh) == 2:
        return np.asarray(mesh[0], dtype=np.float64), np.asarray(mesh[1])
    raise InputError(
        "mesh: expected an Open3D TriangleMesh or a (vertices, triangles) pair, "
        f"got {type(mesh).__name__}"
    )


class MeshDepthRenderer:
    """Renders z-depth maps of one mesh under any pose; the raycasting scene is built once.

    Args:
        vertices: (N, 3) object-frame vertex positions in metres.
        triangles: (M, 3) integer vertex indices, M >= 1.
    """

    def __init__(self, vertices: np.ndarray, triangles: np.ndarray) -> None:
        vertices = check_points(vertices, "vertices", min_count=3)
        triangles = np.asarray(triangles)
        if triangles.ndim != 2 or triangles.shape[1] != 3 or triangles.shape[0] == 0:
            raise InputError(f"triangles: expected a non-empty (M, 3) array, got {triangles.shape}")
        if not np.issubdtype(triangles.dtype, np.integer):
            raise InputError(f"triangles: expected integer vertex indices, got {triangles.dtype}")
        if triangles.min() < 0 or triangles.max() >= len(vertices):
            raise InputError(
                f"triangles: indices must lie in [0, {len(vertices) - 1}], got "
                f"[{triangles.min()}, {triangles.max()}]"
            )
        self._scene = o3d.t.geometry.RaycastingScene()
        self._scene.add_triangles(
            o3d.core.Tensor(vertices.astype(np.float32)),
            o3d.core.Tensor(triangles.astype(np.uint32)),
        )

    @classmethod
    def from_mesh(cls, mesh: Any) -> "MeshDepthRenderer":
        """Build from anything :func:`mesh_arrays` accepts; a renderer is returned as is."""
        if isinstance(mesh, cls):
            return mesh
        return cls(*mesh_arrays(mesh))

    def render(self, T_cam_obj: np.ndarray, K: np.ndarray, width: int, height: int) -> np.ndarray:
        """Z-depth of the mesh posed by ``T_cam_obj``.

        Args:
            T_cam_obj: 4x4 rigid transform, object frame -> camera frame (metres).
            K: 3x3 intrinsics in pixels.
            width, height: image size in pixels.

        Returns:
            (height, width) float32 z-depth in metres, 0 where the ray misses the mesh.
        """
        T_cam_obj = check_transform(T_cam_obj, "T_cam_obj")
        K = check_intrinsics(K)
        width, height = check_image_size(width, height)
        v, u = np.mgrid[0:height, 0:width].astype(np.float64)
        pixels = np.stack([u, v, np.ones_like(u)], axis=-1).reshape(-1, 3)  # (H*W, 3)
        dirs_cam = pixels @ np.linalg.inv(K).T  # (H*W, 3), z component exactly 1
        # Cast in the object frame: the scene stays fixed, the rays move. Rotations keep the
        # direction length, so the hit parameter along a z=1 ray is the z-depth.
        R, t = T_cam_obj[:3, :3], T_cam_obj[:3, 3]
        origin_obj = -R.T @ t  # (3,)
        dirs_obj = dirs_cam @ R  # (H*W, 3) rows are R^T d
        rays = np.concatenate([np.broadcast_to(origin_obj, dirs_obj.shape), dirs_obj], axis=1)
        hit = self._scene.cast_rays(o3d.core.Tensor(rays.astype(np.float32)))
        depth = hit["t_hit"].numpy().reshape(height, width)  # (H, W), inf where missed
        depth = np.where(np.isfinite(depth) & (depth > 0), depth, 0.0)
        return depth.astype(np.float32)


def render_depth(
    vertices: np.ndarray, triangles: np.ndarray, T_cam_obj: np.ndarray, K: np.ndarray,
    width: int, height: int,
) -> np.ndarray:
    """Z-depth map (height, width) float32 metres of a mesh, 0 = no hit; see MeshDepthRenderer.

    For many poses of the same mesh, build a :class:`MeshDepthRenderer` once instead.
    """
    return MeshDepthRenderer(vertices, triangles).render(T_cam_obj, K, width, height)
