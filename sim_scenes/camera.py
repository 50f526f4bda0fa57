"""Pinhole cameras for PyBullet's renderer, in the project's OpenCV convention.

A camera is its intrinsics ``K`` (3x3, pixels, pixel centres at integer coordinates), its image
size ``(width, height)`` and its pose ``T_world_cam`` (x right, y down, z forward). This module is
the one place that converts them into PyBullet's OpenGL view and projection matrices, and the
z-buffer back into metric z-depth.

The tiny renderer (``ER_TINY_RENDERER``) rasterises with a sub-pixel offset: a symmetric OpenGL
frustum puts its principal point at ``(W / 2, H / 2 - 1)`` rather than the ideal
``((W - 1) / 2, (H - 1) / 2)``. :data:`TINY_RENDERER_OFFSET_PX` compensates, so an image rendered
by :func:`render` has exactly the intrinsics ``K`` it was asked for; the test
``test_convention_backprojected_depth_on_mesh_surface`` locks this in (within 1 mm).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordar.errors import InputError
from coordar.geometry.transforms import invert, look_at
from coordar.validation import check_intrinsics, check_transform

#: (du, dv) in pixels: where the tiny renderer puts the principal point relative to the ideal
#: OpenGL convention. Measured by back-projecting a rendered plane (see the module docstring).
TINY_RENDERER_OFFSET_PX = (0.5, -0.5)

#: OpenCV camera frame -> OpenGL camera frame (y up, z backward).
_T_CV_GL = np.diag([1.0, -1.0, -1.0, 1.0])


def projection_matrix(K: np.ndarray, width: int, height: int, near: float, far: float,
                      offset_px: tuple[float, float] = TINY_RENDERER_OFFSET_PX) -> np.ndarray:
    """4x4 OpenGL projection (row-major) whose image, read top row first, has intrinsics ``K``.

    Args:
        K: 3x3 intrinsics in pixels. width, height: image size in pixels.
        near, far: clipping distances in metres (0 < near < far).
        offset_px: the renderer's own principal-point offset, compensated here.
    """
    K = check_intrinsics(K)
    if not 0 < near < far:
        raise InputError(f"near, far: need 0 < near < far, got {near}, {far}")
    fx, fy = K[0, 0], K[1, 1]
    cx, cy = K[0, 2] - offset_px[0], K[1, 2] - offset_px[1]
    return np.array([
        [2 * fx / width, 0.0, 1 - 2 * (cx + 0.5) / width, 0.0],
        [0.0, 2 * fy / height, 2 * (cy + 0.5) / height - 1, 0.0],
        [0.0, 0.0, -(far + near) / (far - near), -2 * far * near / (far - near)],
        [0.0, 0.0, -1.0, 0.0],
    ])


def view_matrix(T_world_cam: np.ndarray) -> np.ndarray:
    """4x4 OpenGL view matrix (row-major; world -> OpenGL camera) of an OpenCV camera pose."""
    T_world_cam = check_transform(T_world_cam, "T_world_cam")
    return _T_CV_GL @ invert(T_world_cam)  # T_gl_cv == T_cv_gl (its own inverse)


def zbuffer_to_depth(zbuffer: np.ndarray, near: float, far: float) -> np.ndarray:
    """OpenGL z-buffer values in [0, 1] -> z-depth along the optical axis in metres (float32).

    Pixels at the far plane (nothing rendered) come back as 0 (invalid).
    """
    zb = np.asarray(zbuffer, dtype=np.float64)
    depth = far * near / (far - (far - near) * zb)
    depth[zb >= 1.0 - 1e-7] = 0.0
    return depth.astype(np.float32)


@dataclass(frozen=True)
class Light:
    """Lighting of one render (PyBullet tiny renderer parameters)."""

    direction: tuple[float, float, float] = (0.3, 0.2, 1.0)
    color: tuple[float, float, float] = (1.0, 1.0, 1.0)
    ambient: float = 0.6
    diffuse: float = 0.35
    specular: float = 0.05
    shadow: bool = False

    @staticmethod
    def random(rng: np.random.Generator) -> "Light":
        """A random light: direction from the upper hemisphere, slightly tinted, varied
        ambient/diffuse balance, shadows half the time."""
        az, el = rng.uniform(0, 2 * np.pi), rng.uniform(np.deg2rad(25), np.deg2rad(85))
        direction = (np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el))
        tint = 1.0 - rng.uniform(0.0, 0.25, size=3)
        return Light(direction=tuple(float(x) for x in direction),
                     color=tuple(float(x) for x in tint / tint.max()),
                     ambient=float(rng.uniform(0.35, 0.75)), diffuse=float(rng.uniform(0.25, 0.6)),
                     specular=float(rng.uniform(0.0, 0.3)), shadow=bool(rng.random() < 0.5))


@dataclass(frozen=True)
class RenderOutput:
    """One rendered image: rgb HxWx3 uint8, depth HxW float32 metres (0 = nothing),
    seg HxW int32 body unique id per pixel (-1 = background)."""

    rgb: np.ndarray
    depth: np.ndarray
    seg: np.ndarray


def render(client: int, T_world_cam: np.ndarray, K: np.ndarray, width: int, height: int,
           near: float = 0.05, far: float = 5.0, light: Light | None = None) -> RenderOutput:
    """Render RGB, z-depth and segmentation with PyBullet's tiny renderer.

    Args:
        client: PyBullet physics client id.
        T_world_cam: 4x4 OpenCV camera pose in the world (metres).
        K: 3x3 intrinsics for a ``width`` x ``height`` image (principal point anywhere: an
            off-centre ``K`` renders a window of a larger virtual image, exactly).
        near, far: clipping distances (metres).
        light: lighting; default :class:`Light`.
    """
    import pybullet as p

    light = light or Light()
    view = view_matrix(T_world_cam)
    proj = projection_matrix(K, width, height, near, far)
    _, _, rgba, zbuf, seg = p.getCameraImage(
        width, height, viewMatrix=view.T.ravel().tolist(), projectionMatrix=proj.T.ravel().tolist(),
        renderer=p.ER_TINY_RENDERER, lightDirection=list(light.direction),
        lightColor=list(light.color), lightAmbientCoeff=light.ambient,
        lightDiffuseCoeff=light.diffuse, lightSpecularCoeff=light.specular,
        shadow=int(light.shadow), flags=0,
        physicsClientId=client)
    rgba = np.asarray(rgba, dtype=np.uint8).reshape(height, width, 4)
    depth = zbuffer_to_depth(np.asarray(zbuf, dtype=np.float32).reshape(height, width), near, far)
    seg = np.asarray(seg, dtype=np.int32).reshape(height, width)
    depth[seg < 0] = 0.0
    return RenderOutput(rgb=np.ascontiguousarray(rgba[..., :3]), depth=depth, seg=seg)


def orbit_pose(target: np.ndarray, distance: float, azimuth: float, elevation: float,
               roll: float = 0.0) -> np.ndarray:
    """``T_world_cam`` of a camera on a sphere of radius ``distance`` (m) around ``target``,
    looking at it; azimuth about world z and elevation above the horizontal plane (radians),
    then rolled by ``roll`` radians about its optical axis."""
    target = np.asarray(target, dtype=np.float64).reshape(3)
    direction = np.array([np.cos(elevation) * np.cos(azimuth),
                          np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    T = look_at(target + distance * direction, target)
    if roll:
        c, s = np.cos(roll), np.sin(roll)
        T[:3, :3] = T[:3, :3] @ np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    return T


def window_intrinsics(points_cam: np.ndarray, size_px: int, margin: float) -> np.ndarray:
    """Intrinsics of a ``size_px`` square image framing the projection of ``points_cam``.

    The window is the square around the points' projected bounding box (normalised image
    plane), ``margin`` times its longer side; it is a window of an ideal camera looking along
    the same optical axis, so the intrinsics are exact (off-centre principal point allowed).
    """
    pts = np.asarray(points_cam, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0:
        raise InputError(f"points_cam: expected (N, 3), got {pts.shape}")
    if (pts[:, 2] <= 1e-6).any():
        raise InputError("points_cam: some points are behind the camera")
    xy = pts[:, :2] / pts[:, 2:3]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    side = float(max(hi - lo)) * margin
    center = (lo + hi) / 2.0
    f = size_px / side
    x0, y0 = center - side / 2.0
    # pixel u covers [x0 + u s/R, x0 + (u + 1) s/R]: its centre x = x0 + (u + 0.5) s / R.
    return np.array([[f, 0.0, -x0 * f - 0.5], [0.0, f, -y0 * f - 0.5], [0.0, 0.0, 1.0]])
