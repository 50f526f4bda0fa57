"""Zoom-in crops rendered directly around the target, with exact intrinsics.

Rendering a whole 640x480 frame to keep a 128 px crop wastes most of the renderer's time, so
:func:`render_target_crop` renders a small square *window* of an ideal camera: the window frames
the target's projected silhouette (``window_margin`` times its bounding square) at
``render_px`` pixels, which is exactly a crop of a larger virtual image (an off-centre principal
point in ``K``). The zoom-in crop is then taken from the window as the estimator takes it from a
full frame (:func:`coordar.geometry.crop.square_box_from_mask` with padding 1.4 around the
*visible* mask; RGB bilinear, depth and mask nearest), so ``K_crop = A @ K_window`` is exact.
If the crop box reaches outside the window (heavy occlusion near the silhouette's edge), the crop
window itself is rendered at the crop size instead.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from coordar.geometry.crop import crop_affine, crop_intrinsics, square_box_from_mask, warp_image
from coordar.geometry.transforms import invert, transform_points
from sim_scenes.camera import window_intrinsics
from sim_scenes.noise import DepthNoise
from sim_scenes.objects import load_object_mesh
from sim_scenes.scene import TabletopScene

#: Padding of the zoom-in crop around the visible mask's bounding square (as in inference).
CROP_PADDING = 1.4


@dataclass(frozen=True)
class CropView:
    """A zoom-in crop of the target.

    Attributes:
        rgb: RxRx3 uint8 (background not cleaned). depth: RxR float32 metres, 0 = invalid.
        mask: RxR bool, the target's visible pixels. K: 3x3 crop intrinsics.
        T_cam_obj: 4x4 target pose in the camera. T_world_cam: 4x4 camera pose.
        visib_fract: visible / unoccluded silhouette pixels of the target, in [0, 1].
    """

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    K: np.ndarray
    T_cam_obj: np.ndarray
    T_world_cam: np.ndarray
    visib_fract: float


def silhouette_mask(vertices_cam: np.ndarray, faces: np.ndarray, K: np.ndarray, width: int,
                    height: int, supersample: int = 4) -> np.ndarray:
    """HxW bool: the unoccluded silhouette of a mesh (vertices in the camera frame, metres).

    Rasterised with OpenCV on a ``supersample`` x finer grid; a pixel belongs to the silhouette
    when at least half of it is covered, which matches the renderer's pixel-centre sampling on
    average. Vertices must be in front of the camera.
    """
    s = int(supersample)
    uv = vertices_cam[:, :2] / vertices_cam[:, 2:3] * np.diag(K)[:2] + K[:2, 2]
    uv_fine = (uv + 0.5) * s - 0.5  # pixel centres at integers on the fine grid too
    shift = 3
    poly = np.round(uv_fine[faces] * (1 << shift)).astype(np.int32)  # (F, 3, 2)
    # front-facing triangles suffice for a closed mesh; each one filled on its own (a single
    # fillPoly call would apply the even-odd rule where triangles overlap)
    e1, e2 = poly[:, 1] - poly[:, 0], poly[:, 2] - poly[:, 0]
    cross = e1[:, 0].astype(np.int64) * e2[:, 1] - e1[:, 1].astype(np.int64) * e2[:, 0]
    front = poly[cross > 0] if (cross > 0).any() else poly
    fine = np.zeros((height * s, width * s), np.uint8)
    for tri in front:
        cv2.fillConvexPoly(fine, tri, 1, lineType=cv2.LINE_8, shift=shift)
    coverage = fine.reshape(height, s, width, s).mean(axis=(1, 3))
    return coverage >= 0.5


def render_target_crop(scene: TabletopScene, T_world_cam: np.ndarray, crop_px: int = 128,
                       render_px: int = 160, window_margin: float = 1.65,
                       noise: DepthNoise | None = None, rng: np.random.Generator | None = None,
                       min_pixels: int = 64) -> CropView | None:
    """Render the scene's target from ``T_world_cam`` and return its zoom-in crop.

    Args:
        scene: a built :class:`~sim_scenes.scene.TabletopScene`.
        T_world_cam: 4x4 OpenCV camera pose; the target must be in front of it.
        crop_px: crop side R. render_px: side of the rendered window (sets the detail).
        window_margin: window side / side of the target's projected bounding square.
        noise: optional depth noise model, applied at window resolution (needs ``rng``).
        min_pixels: fewest visible target pixels in the window; below, returns None.

    Returns:
        The crop, or None when the target is not visible enough.
    """
    assert scene.target is not None, "build() the scene first"
    record = scene.target.record
    mesh = load_object_mesh(record.mesh_path)
    T_cam_obj = invert(T_world_cam) @ scene.object_pose(scene.target)
    verts_cam = transform_points(T_cam_obj, mesh.vertices * np.asarray(record.mesh_scale))
    if (verts_cam[:, 2] < 0.03).any():
        return None
    K_win = window_intrinsics(verts_cam, render_px, window_margin)
    out = scene.render(T_world_cam, K_win, render_px, render_px)
    mask = out.seg == scene.target.body_id
    if mask.sum() < min_pixels:
        return None
    silhouette = silhouette_mask(verts_cam, mesh.faces, K_win, render_px, render_px)
    visib = float(mask.sum()) / float(max((silhouette | mask).sum(), 1))
    depth = out.depth
    if noise is not None:
        depth = noise.apply(depth, rng if rng is not None else np.random.default_rng(0))
    box = square_box_from_mask(mask, CROP_PADDING)
    A = crop_affine(box, crop_px)
    K_crop = crop_intrinsics(K_win, A)
    inside = (box.x0 >= -0.5 and box.y0 >= -0.5 and box.x0 + box.size <= render_px - 0.5
              and box.y0 + box.size <= render_px - 0.5)
    if inside:
        rgb = warp_image(out.rgb, A, crop_px, nearest=False)
        depth_c = warp_image(depth, A, crop_px, nearest=True)
        mask_c = warp_image(mask, A, crop_px, nearest=True)
    else:  # render the crop window itself
        out2 = scene.render(T_world_cam, K_crop, crop_px, crop_px)
        rgb, depth_c, mask_c = out2.rgb, out2.depth, out2.seg == scene.target.body_id
        if noise is not None:
            depth_c = noise.apply(depth_c, rng if rng is not None else np.random.default_rng(0))
    if not (mask_c & (depth_c > 0)).any():
        return None
    return CropView(rgb=rgb, depth=depth_c.astype(np.float32), mask=mask_c, K=K_crop,
                    T_cam_obj=T_cam_obj, T_world_cam=np.asarray(T_world_cam, dtype=np.float64),
                    visib_fract=min(visib, 1.0))
