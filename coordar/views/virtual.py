"""Virtual reference views: a posed RGB-D reference re-rendered from turned viewpoints.

The network's hard case is a query seen from far round the object from its reference (bench,
one reference: ADD 92 % at 0-30 degrees of relative rotation, 40 % at 60-90). A reference's own
coloured surface, turned about its centre and splatted into a virtual camera, is a view of the
object from part of the way round, with a known pose: the network reads it like any reference
(training masked out parts of the reference, which is what the unseen side of a turned surface
looks like), and each virtual view adds a hypothesis for the selector to weigh against the real
references.

The turned viewpoints sit on a cone of half-angle ``angle_deg`` around the reference's viewing
direction, evenly spaced about it: rotation axes in the image plane of the reference camera.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_erosion

from coordar.errors import InputError
from coordar.geometry.transforms import axis_angle_to_matrix, make_transform, transform_points
from coordar.selection.render import render_points
from coordar.selection.surface import reference_surface
from coordar.types import RGBDView


def splat_and_fill(points_cam: np.ndarray, colors: np.ndarray, K: np.ndarray,
                   shape: tuple[int, int], tol_m: float, splat_px: int = 1, fill_px: int = 3
                   ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`surface_view`'s picture of camera-frame points (N, 3) on an (H, W) canvas: a
    coarser splat fills a pixel left empty, or one whose depth lies more than ``tol_m`` metres
    behind it (the far side showing through); ``splat_px``, ``fill_px`` as there.

    Returns:
        depth: HxW float32 metres, 0 where empty. image: HxWx3 float32 RGB in [0, 1].
    """
    depth = np.zeros(shape, np.float32)
    image = np.zeros(tuple(shape) + (3,), np.float32)
    for radius in sorted({0, splat_px, max(fill_px, splat_px)}):
        d, im = render_points(points_cam, K, shape, radius, colors)
        region = d > 0
        if radius > splat_px:
            region = binary_erosion(region, np.ones((3, 3), bool), iterations=radius - splat_px)
        fill = region & ((depth == 0) | (depth > d + tol_m))
        depth = np.where(fill, d, depth)
        image = np.where(fill[..., None], im, image)
    return depth, image


def surface_view(points_obj: np.ndarray, colors: np.ndarray, T_cam_obj: np.ndarray,
                 K: np.ndarray, shape: tuple[int, int], splat_px: int = 1, fill_px: int = 3
                 ) -> RGBDView:
    """A coloured object-frame point cloud seen by a camera at ``T_cam_obj``, as a posed view.

    Coarser and coarser splats fill what the finer ones left empty (or let the far side show
    through), so a pixel's depth is that of a point that landed on it whenever one did.

    Args:
        points_obj: (N, 3) metres in the object frame. colors: (N, 3) RGB in [0, 1].
        T_cam_obj: 4x4 pose of the object in the virtual camera. K: 3x3 intrinsics.
        shape: (H, W) of the image.
        splat_px: each point covers ``2 * splat_px + 1`` pixels square.
        fill_px: gaps a surface opens when seen more obliquely are filled from a rendering
            with this coarser splat, inside its silhouette shrunk back by the difference, so
            the outline does not grow.

    Raises:
        InputError: nothing of the cloud lands in the image.
    """
    points_cam = transform_points(T_cam_obj, points_obj)
    tol = 0.05 * float(np.linalg.norm(points_obj.max(axis=0) - points_obj.min(axis=0)))
    # everything happens on the box the splats can reach (the object covers a small part of
    # the image), then goes into the full frame
    H, W = shape
    reach = max(fill_px, splat_px) + 1
    z = points_cam[:, 2]
    front = z > 1e-6
    if not front.any():
        raise InputError("T_cam_obj: the surface falls outside the image")
    u = K[0, 0] * points_cam[front, 0] / z[front] + K[0, 2]
    v = K[1, 1] * points_cam[front, 1] / z[front] + K[1, 2]
    x0, x1 = (int(np.clip(np.floor(u.min()) - reach, 0, W)),
              int(np.clip(np.ceil(u.max()) + reach + 1, 0, W)))
    y0, y1 = (int(np.clip(np.floor(v.min()) - reach, 0, H)),
              int(np.clip(np.ceil(v.max()) + reach + 1, 0, H)))
    if x0 >= x1 or y0 >= y1:
        raise InputError("T_cam_obj: the surface falls outside the image")
    K_box = K.astype(np.float64).copy()
    K_box[0, 2] -= x0
    K_box[1, 2] -= y0
    depth_box, image_box = splat_and_fill(points_cam, colors, K_box, (y1 - y0, x1 - x0), tol,
                                          splat_px, fill_px)
    depth = np.zeros(shape, np.float32)
    depth[y0:y1, x0:x1] = depth_box
    mask = depth > 0
    if not mask.any():
        raise InputError("T_cam_obj: the surface falls outside the image")
    rgb = np.zeros(tuple(shape) + (3,), np.uint8)
    rgb[y0:y1, x0:x1] = np.clip(np.rint(image_box * 255.0), 0, 255).astype(np.uint8)
    return RGBDView(rgb=rgb, depth=depth, mask=mask, K=K, T_cam_obj=T_cam_obj)


def turned_view(reference: RGBDView, R_vcam_cam: np.ndarray, splat_px: int = 1,
                fill_px: int = 3) -> RGBDView:
    """The reference's visible surface seen by a camera turned by ``R_vcam_cam`` about it.

    The rotation pivots on the centroid ``c`` of the reference's visible points, so the virtual
    camera keeps the reference camera's distance and intrinsics:
    ``p_vcam = R (p_cam - c) + c``, ``T_vcam_obj = T_vcam_cam T_cam_obj``.

    Args:
        reference: a posed view (``T_cam_obj`` set).
        R_vcam_cam: 3x3 rotation, reference camera frame -> virtual camera frame.
        splat_px, fill_px: as in :func:`surface_view`.

    Returns:
        A posed RGBDView of the same size and ``K``: RGB from the reference's pixels, z-depth,
        mask = rendered pixels, ``T_cam_obj`` = the virtual camera's object pose.

    Raises:
        InputError: unposed reference, or a turn that leaves nothing in front of the camera.
    """
    return _turned(reference, reference_surface(reference, max_points=None), R_vcam_cam,
                   splat_px, fill_px)


def _turned(reference: RGBDView, surface: tuple[np.ndarray, np.ndarray], R_vcam_cam: np.ndarray,
            splat_px: int = 1, fill_px: int = 3) -> RGBDView:
    """:func:`turned_view` from the reference's
    :func:`~coordar.selection.surface.reference_surface`."""
    points_obj, colors = surface
    center = transform_points(reference.T_cam_obj, points_obj.mean(axis=0)[None])[0]
    T_vcam_cam = make_transform(R_vcam_cam, center - R_vcam_cam @ center)
    return surface_view(points_obj, colors, T_vcam_cam @ reference.T_cam_obj, reference.K,
                        reference.shape, splat_px, fill_px)


def virtual_turns(count: int, angle_deg: float = 50.0, roll_deg: float = 0.0) -> list[np.ndarray]:
    """The 3x3 rotations ``R_vcam_cam`` of :func:`virtual_references`: ``count`` turns by
    ``angle_deg`` about axes evenly spaced in the reference camera's image plane (``count = 4``:
    turned up, down, left and right), then, with ``roll_deg`` > 0, two rolls by +``roll_deg``
    and -``roll_deg`` about its viewing direction."""
    if count < 0:
        raise InputError(f"count: expected >= 0 virtual views, got {count}")
    if not 0.0 < angle_deg < 180.0:
        raise InputError(f"angle_deg: expected an angle in (0, 180) degrees, got {angle_deg}")
    if not 0.0 <= roll_deg < 180.0:
        raise InputError(f"roll_deg: expected an angle in [0, 180) degrees, got {roll_deg}")
    axes = [np.array([np.cos(2.0 * np.pi * k / count), np.sin(2.0 * np.pi * k / count), 0.0])
            for k in range(count)]  # in the reference camera's image plane
    turns = [axis_angle_to_matrix(axis, np.deg2rad(angle_deg)) for axis in axes]
    if roll_deg > 0.0:
        turns += [axis_angle_to_matrix(np.array([0.0, 0.0, 1.0]), np.deg2rad(sign * roll_deg))
                  for sign in (1.0, -1.0)]
    return turns


def virtual_references(reference: RGBDView, count: int, angle_deg: float = 50.0,
                       roll_deg: float = 0.0) -> list[RGBDView]:
    """The reference turned by each of :func:`virtual_turns` (``count``, ``angle_deg``,
    ``roll_deg``): the rolled views show the same surface with the image turned in its plane,
    for the network is not rotation-invariant, and a query rolled far from its reference is one
    it reads badly."""
    turns = virtual_turns(count, angle_deg, roll_deg)
    if not turns:
        return []
    surface = reference_surface(reference, max_points=None)  # back-projected once for all views
    return [_turned(reference, surface, R) for R in turns]
