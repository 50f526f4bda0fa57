"""Annotated full frames of a cluttered tabletop scene: every object's pose and masks.

For datasets in which an image annotates every object it shows (the BOP format): cameras on a
ring around the target of a settled :class:`~sim_scenes.scene.TabletopScene`, and per frame the
rendered RGB and z-depth (with the sensor noise model when asked) and, for the target and every
distractor, its ``T_cam_obj``, its visible mask (the renderer's segmentation) and its full
silhouette (the mesh rasterised alone, :func:`sim_scenes.render.silhouette_mask`, counted past
the image border too, as the BOP toolkit counts ``px_count_all``).

The annotated objects stay where physics left them for the whole sequence; with probability
``occlusion_rate`` a frame gets an occluder (a textured box or cylinder, not annotated) between
the camera and the target, removed before the next frame.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordar.errors import InputError
from coordar.geometry.transforms import invert, transform_points
from sim_scenes.camera import orbit_pose
from sim_scenes.noise import DepthNoise
from sim_scenes.objects import ObjectRecord, load_object_mesh, model_vertices
from sim_scenes.render import silhouette_mask
from sim_scenes.scene import Body, TabletopScene


@dataclass(frozen=True)
class FrameConfig:
    """The cameras of an annotated sequence.

    Attributes:
        width, height: image size in pixels. fov_y_deg: vertical field of view.
        fill: (min, max) fraction of the image height the target's diameter spans.
        elevation_deg: (min, max) camera elevation above the table, degrees.
        occlusion_rate: probability that a frame gets an occluder in front of the target.
        noise: apply the depth-sensor noise model to the depth.
    """

    width: int = 640
    height: int = 480
    fov_y_deg: float = 45.0
    fill: tuple[float, float] = (0.12, 0.25)
    elevation_deg: tuple[float, float] = (20.0, 70.0)
    occlusion_rate: float = 0.3
    noise: bool = True

    def __post_init__(self) -> None:
        if self.width < 8 or self.height < 8:
            raise InputError(f"width, height: too small, got {self.width}x{self.height}")
        if not 0 < self.fill[0] <= self.fill[1]:
            raise InputError(f"fill: need 0 < min <= max, got {self.fill}")
        if not 0 <= self.elevation_deg[0] <= self.elevation_deg[1] <= 90:
            raise InputError(f"elevation_deg: need 0 <= min <= max <= 90, got "
                             f"{self.elevation_deg}")
        if not 0.0 <= self.occlusion_rate <= 1.0:
            raise InputError(f"occlusion_rate: must lie in [0, 1], got {self.occlusion_rate}")


@dataclass(frozen=True)
class FrameObject:
    """One object seen in a frame.

    Attributes:
        record: the object. T_cam_obj: 4x4 pose of its mesh frame in the camera, metres.
        mask: HxW bool, the full silhouette inside the image (it holds ``mask_visib``).
        mask_visib: HxW bool, its visible pixels.
        px_count_all: silhouette pixels, those past the image border included.
        bbox_obj: ``[x, y, w, h]`` of the whole silhouette (``w = x_max - x_min``), which may
            cross the border.
    """

    record: ObjectRecord
    T_cam_obj: np.ndarray
    mask: np.ndarray
    mask_visib: np.ndarray
    px_count_all: int
    bbox_obj: tuple[int, int, int, int]


@dataclass(frozen=True)
class AnnotatedFrame:
    """rgb HxWx3 uint8, depth HxW float32 metres (0 = invalid), K 3x3, T_world_cam 4x4, the
    target first in ``objects``, and whether an occluder stood in front of the target."""

    rgb: np.ndarray
    depth: np.ndarray
    K: np.ndarray
    T_world_cam: np.ndarray
    objects: tuple[FrameObject, ...]
    occluded: bool


def full_silhouette(vertices_cam: np.ndarray, faces: np.ndarray, K: np.ndarray, width: int,
                    height: int) -> tuple[np.ndarray, int, tuple[int, int, int, int]] | None:
    """The silhouette of a mesh rasterised in a window around its projection.

    Returns:
        (HxW bool inside the image, pixels in all, ``[x, y, w, h]`` in image coordinates), or
        None when a vertex is at or behind the camera (no bounded projection).
    """
    if (vertices_cam[:, 2] <= 1e-3).any():
        return None
    uv = vertices_cam[:, :2] / vertices_cam[:, 2:3] * np.diag(K)[:2] + K[:2, 2]
    x0, y0 = np.floor(uv.min(axis=0)).astype(int) - 1
    x1, y1 = np.ceil(uv.max(axis=0)).astype(int) + 2
    if x1 <= 0 or y1 <= 0 or x0 >= width or y0 >= height:  # entirely outside the image
        return np.zeros((height, width), bool), 0, (-1, -1, -1, -1)
    if (x1 - x0) * (y1 - y0) > 16 * width * height:  # very close: clip to a bounded window
        x0, y0 = max(x0, -width), max(y0, -height)
        x1, y1 = min(x1, 2 * width), min(y1, 2 * height)
    K_win = K.copy()
    K_win[0, 2] -= x0
    K_win[1, 2] -= y0
    window = silhouette_mask(vertices_cam, faces, K_win, x1 - x0, y1 - y0)
    inside = np.zeros((height, width), bool)
    ix0, iy0, ix1, iy1 = max(x0, 0), max(y0, 0), min(x1, width), min(y1, height)
    inside[iy0:iy1, ix0:ix1] = window[iy0 - y0:iy1 - y0, ix0 - x0:ix1 - x0]
    ys, xs = np.nonzero(window)
    if len(xs) == 0:
        return inside, 0, (-1, -1, -1, -1)
    box = (int(xs.min() + x0), int(ys.min() + y0), int(xs.max() - xs.min()),
           int(ys.max() - ys.min()))
    return inside, int(window.sum()), box


def camera_ring(n: int, centre: np.ndarray, diameter_m: float, K: np.ndarray,
                config: FrameConfig, rng: np.random.Generator) -> list[np.ndarray]:
    """``n`` camera poses ``T_world_cam`` looking at ``centre``: azimuths evenly around the
    circle from a random start (each jittered by a quarter step), elevation and distance
    (the target filling ``config.fill`` of the image height) drawn per camera."""
    if n < 1:
        raise InputError(f"n: need at least one camera, got {n}")
    start = rng.uniform(0, 2 * np.pi)
    step = 2 * np.pi / n
    lo, hi = (diameter_m * K[1, 1] / (f * config.height) for f in config.fill[::-1])
    poses = []
    for i in range(n):
        az = start + i * step + rng.uniform(-0.25, 0.25) * step
        el = np.deg2rad(rng.uniform(*config.elevation_deg))
        poses.append(orbit_pose(centre, rng.uniform(lo, hi), az, el))
    return poses


def _annotate(scene: TabletopScene, body: Body, T_world_cam: np.ndarray, K: np.ndarray,
              seg: np.ndarray, config: FrameConfig) -> FrameObject:
    record = body.record
    T_cam_obj = invert(T_world_cam) @ scene.object_pose(body)
    visib = seg == body.body_id
    verts_cam = transform_points(T_cam_obj, model_vertices(record))
    sil = full_silhouette(verts_cam, load_object_mesh(record.mesh_path).faces, K,
                          config.width, config.height)
    if sil is None:  # reaching behind the camera: only what is seen can be counted
        mask, count, box = visib, int(visib.sum()), None
    else:
        inside, count, box = sil
        mask = inside | visib  # the segmentation is the truth at the silhouette's edge
        count += int((visib & ~inside).sum())
    ys, xs = np.nonzero(mask)
    if len(xs):  # the box holds the silhouette past the border and every pixel of the mask
        lo = [xs.min(), ys.min()]
        hi = [xs.max(), ys.max()]
        if box is not None and box[2] >= 0:
            lo = [min(lo[0], box[0]), min(lo[1], box[1])]
            hi = [max(hi[0], box[0] + box[2]), max(hi[1], box[1] + box[3])]
        box = (int(lo[0]), int(lo[1]), int(hi[0] - lo[0]), int(hi[1] - lo[1]))
    elif box is None:
        box = (-1, -1, -1, -1)
    return FrameObject(record, T_cam_obj, mask, visib, count, box)


def render_frames(scene: TabletopScene, n: int, config: FrameConfig, rng: np.random.Generator,
                  occluder_pool: list[ObjectRecord] = ()) -> list[AnnotatedFrame]:
    """``n`` annotated frames of a built scene (see the module docstring).

    Args:
        scene: a built, settled scene. n: frames. config: cameras, occluders, noise.
        rng: every random choice comes from it.
        occluder_pool: passed to :meth:`TabletopScene.add_occluder`.
    """
    from coordar.geometry.camera import intrinsics_from_fov

    if scene.target is None:
        raise InputError("scene: build() it first")
    K = intrinsics_from_fov(config.width, config.height, config.fov_y_deg)
    noise = DepthNoise() if config.noise else None
    bodies = [scene.target] + list(scene.distractors)
    frames = []
    for T_world_cam in camera_ring(n, scene.target_center(), scene.target.record.diameter_m, K,
                                   config, rng):
        occluded = bool(rng.random() < config.occlusion_rate)
        occluder = scene.add_occluder(T_world_cam, rng, list(occluder_pool)) if occluded else None
        try:
            out = scene.render(T_world_cam, K, config.width, config.height)
        finally:
            if occluder is not None:
                scene.remove(occluder)
        depth = noise.apply(out.depth, rng) if noise is not None else out.depth
        objects = tuple(_annotate(scene, b, T_world_cam, K, out.seg, config) for b in bodies)
        frames.append(AnnotatedFrame(out.rgb, depth.astype(np.float32), K,
                                     np.asarray(T_world_cam, dtype=np.float64), objects,
                                     occluded))
    return frames
