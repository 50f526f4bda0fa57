"""Triangle meshes from OBJ and STL files, without a mesh library.

A :class:`Mesh` holds vertices in the file's own units and frame; scaling to metres happens in
:mod:`sim_scenes.objects`. OBJ texture coordinates and the diffuse texture named in the MTL file
are kept when present (``Mesh.corner_uvs``, ``Mesh.texture_path``), so textured OBJ files render
with their own appearance.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass

import numpy as np

from coordar.errors import InputError


class MeshLoadError(InputError):
    """A mesh file is missing, unreadable or has no triangles."""


@dataclass(frozen=True)
class Mesh:
    """A triangle mesh.

    Attributes:
        vertices: (V, 3) float64, file units.
        faces: (F, 3) int64 vertex indices, counter-clockwise seen from outside.
        corner_uvs: (F, 3, 2) float32 texture coordinates per face corner (whenever every face
            has them, with or without a texture), or None.
        texture_path: the diffuse texture image (OBJ ``map_Kd``), or None.
        color: (4,) RGBA in [0, 1], the diffuse colour (OBJ ``Kd``) or a neutral grey.
    """

    vertices: np.ndarray
    faces: np.ndarray
    corner_uvs: np.ndarray | None = None
    texture_path: str | None = None
    color: tuple[float, float, float, float] = (0.7, 0.7, 0.7, 1.0)

    def face_areas(self, scale: float = 1.0) -> np.ndarray:
        """(F,) triangle areas in (file units x scale)^2."""
        tri = self.vertices[self.faces] * scale
        return 0.5 * np.linalg.norm(np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0]), axis=1)

    def vertex_normals(self) -> np.ndarray:
        """(V, 3) unit normals: area-weighted mean of the adjacent face normals."""
        tri = self.vertices[self.faces]
        fn = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # area-weighted
        vn = np.zeros_like(self.vertices)
        for k in range(3):
            np.add.at(vn, self.faces[:, k], fn)
        norm = np.linalg.norm(vn, axis=1, keepdims=True)
        return vn / np.where(norm > 1e-12, norm, 1.0)

    def sample_surface(self, n: int, rng: np.random.Generator, scale: float = 1.0) -> np.ndarray:
        """(n, 3) points drawn uniformly (by area) on the surface, in file units x ``scale``."""
        from coordar.geometry.surface import sample_surface

        if not self.face_areas().sum() > 0:
            raise MeshLoadError("mesh: zero surface area")
        return sample_surface(self.vertices, self.faces, n, rng) * scale


def diameter(points: np.ndarray) -> float:
    """Largest distance between two of the (N, 3) points (exact, via their convex hull)."""
    pts = np.asarray(points, dtype=np.float64)
    if len(pts) > 4:
        try:
            from scipy.spatial import ConvexHull
            pts = pts[ConvexHull(pts).vertices]
        except Exception:  # flat or degenerate: brute force on all points
            pass
    best = 0.0
    for i in range(0, len(pts), 512):
        d = np.linalg.norm(pts[i:i + 512, None, :] - pts[None, :, :], axis=-1)
        best = max(best, float(d.max()))
    return best


def load_mesh(path: str | os.PathLike) -> Mesh:
    """Load an OBJ or STL (ASCII or binary) file.

    Raises:
        MeshLoadError: unknown extension, unreadable file, or no triangles.
    """
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise MeshLoadError(f"mesh: no such file {path}")
    ext = os.path.splitext(path)[1].lower()
    try:
        if ext == ".obj":
            mesh = _load_obj(path)
        elif ext == ".stl":
            mesh = _load_stl(path)
        else:
            raise MeshLoadError(f"mesh: unsupported format {ext!r} ({path})")
    except MeshLoadError:
        raise
    except Exception as exc:  # parse errors of any kind
        raise MeshLoadError(f"mesh: cannot parse {path}: {exc}") from exc
    if len(mesh.faces) == 0 or len(mesh.vertices) < 3:
        raise MeshLoadError(f"mesh: no triangles in {path}")
    if not np.isfinite(mesh.vertices).all():
        raise MeshLoadError(f"mesh: non-finite vertices in {path}")
    if mesh.faces.max() >= len(mesh.vertices) or mesh.faces.min() < 0:
        raise MeshLoadError(f"mesh: face index out of range in {path}")
    return mesh


def _load_obj(path: str) -> Mesh:
    verts, uvs, faces, face_uvs = [], [], [], []
    mtllib, has_uv = None, True
    with open(path, "r", errors="replace") as f:
        for line in f:
            parts = line.split()
            if not parts:
                continue
            tag = parts[0]
            if tag == "v":
                verts.append([float(x) for x in parts[1:4]])
            elif tag == "vt":
                uvs.append([float(parts[1]), float(parts[2]) if len(parts) > 2 else 0.0])
            elif tag == "f":
                corners = [c.split("/") for c in parts[1:]]
                vi = [_obj_index(c[0], len(verts)) for c in corners]
                ti = [_obj_index(c[1], len(uvs)) if len(c) > 1 and c[1] else -1 for c in corners]
                for k in range(1, len(vi) - 1):  # fan triangulation
                    faces.append([vi[0], vi[k], vi[k + 1]])
                    face_uvs.append([ti[0], ti[k], ti[k + 1]])
                    has_uv &= min(ti[0], ti[k], ti[k + 1]) >= 0
            elif tag == "mtllib" and mtllib is None:
                mtllib = line.split(None, 1)[1].strip()
    vertices = np.asarray(verts, dtype=np.float64).reshape(-1, 3)
    faces_arr = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
    color, texture = (0.7, 0.7, 0.7, 1.0), None
    if mtllib:
        color, texture = _read_mtl(os.path.join(os.path.dirname(path), mtllib))
    corner_uvs = None
    if has_uv and uvs and len(faces):  # kept without a texture too (label textures use them)
        corner_uvs = np.asarray(uvs, dtype=np.float32)[np.asarray(face_uvs)]  # (F, 3, 2)
    else:
        texture = None
    return Mesh(vertices, faces_arr, corner_uvs, texture, color)


def _obj_index(token: str, count: int) -> int:
    i = int(token)
    return i - 1 if i > 0 else count + i


def _read_mtl(path: str) -> tuple[tuple[float, float, float, float], str | None]:
    """The first material's diffuse colour and the first diffuse texture that exists."""
    color, texture = None, None
    if not os.path.isfile(path):
        return (0.7, 0.7, 0.7, 1.0), None
    with open(path, "r", errors="replace") as f:
        for line in f:
            parts = line.split()
            if len(parts) >= 4 and parts[0] == "Kd" and color is None:
                color = tuple(float(x) for x in parts[1:4]) + (1.0,)
            elif len(parts) >= 2 and parts[0] == "map_Kd" and texture is None:
                candidate = os.path.join(os.path.dirname(path), parts[-1])
                if os.path.isfile(candidate):
                    texture = candidate
    return color or (0.7, 0.7, 0.7, 1.0), texture


def _load_stl(path: str) -> Mesh:
    with open(path, "rb") as f:
        data = f.read()
    if len(data) >= 84:
        (count,) = struct.unpack_from("<I", data, 80)
        if 84 + 50 * count == len(data):  # binary
            rec = np.frombuffer(data, dtype=np.dtype([
                ("n", "<f4", 3), ("v", "<f4", (3, 3)), ("attr", "<u2")]), count=count, offset=84)
            tri = rec["v"].astype(np.float64)
            return _weld(tri)
    text = data.decode("ascii", errors="replace")
    coords = [[float(x) for x in line.split()[1:4]]
              for line in text.splitlines() if line.strip().startswith("vertex")]
    tri = np.asarray(coords, dtype=np.float64).reshape(-1, 3, 3)
    return _weld(tri)


def _weld(tri: np.ndarray) -> Mesh:
    """(F, 3, 3) triangle soup -> indexed mesh with exactly repeated vertices merged."""
    flat = tri.reshape(-1, 3)
    vertices, inverse = np.unique(flat, axis=0, return_inverse=True)
    return Mesh(vertices, inverse.reshape(-1, 3).astype(np.int64))
