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
Two more virtual views roll the reference a quarter turn each way about its viewing direction
(:func:`rolled_view`, exact: the pixels permuted, nothing rendered): the network is not
rotation-invariant in the image plane, and a query rolled far from its reference is one it reads
badly.
"""

from __future__ import annotations

import numpy as np
from scipy.ndimage import binary_erosion

from coordar.errors import InputError
from coordar.geometry.camera import ROLL_90, rolled_intrinsics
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


def rolled_view(view: RGBDView, turns: int = 1) -> RGBDView:
    """``view`` as its camera rolled by ``turns`` quarter turns about the viewing direction
    sees it, exactly: each image turned by ``np.rot90`` (a pixel ``(u, v)`` goes to
    ``(v, W - 1 - u)``), ``K`` by :func:`~coordar.geometry.camera.rolled_intrinsics` and the
    pose to ``ROLL_90 @ T_cam_obj`` (:data:`~coordar.geometry.camera.ROLL_90`) per turn.

    Args:
        view: any view; a posed one stays posed.
        turns: quarter turns, any integer (4 and 0 leave the view as it is; -1 is 3).

    Returns:
        An RGBDView of shape (W, H) for an odd ``turns``, (H, W) for an even one.
    """
    turns = int(turns) % 4
    if turns == 0:
        return view
    T_roll = np.eye(4)
    T_roll[:3, :3] = ROLL_90
    K, T = np.asarray(view.K, np.float64), view.T_cam_obj
    for i in range(turns):  # the image's width before each turn: W, then H, then W
        K = rolled_intrinsics(K, view.shape[(i + 1) % 2])
        T = None if T is None else T_roll @ T
    turn = (lambda a: np.ascontiguousarray(np.rot90(a, turns, axes=(0, 1))))
    return RGBDView(rgb=turn(view.rgb), depth=turn(view.depth), mask=turn(view.mask), K=K,
                    T_cam_obj=T)


def virtual_turns(count: int, angle_deg: float = 50.0) -> list[np.ndarray]:
    """The 3x3 rotations ``R_vcam_cam`` of :func:`virtual_references`' turned views: ``count``
    turns by ``angle_deg`` about axes evenly spaced in the reference camera's image plane
    (``count = 4``: turned up, down, left and right)."""
    if count < 0:
        raise InputError(f"count: expected >= 0 virtual views, got {count}")
    if not 0.0 < angle_deg < 180.0:
        raise InputError(f"angle_deg: expected an angle in (0, 180) degrees, got {angle_deg}")
    axes = [np.array([np.cos(2.0 * np.pi * k / count), np.sin(2.0 * np.pi * k / count), 0.0])
            for k in range(count)]  # in the reference camera's image plane
    return [axis_angle_to_matrix(axis, np.deg2rad(angle_deg)) for axis in axes]


def virtual_references(reference: RGBDView, count: int, angle_deg: float = 50.0
                       ) -> list[RGBDView]:
    """The reference turned by each of :func:`virtual_turns` (``count``, ``angle_deg``), then
    rolled a quarter turn each way about its viewing direction (:func:`rolled_view`, turns 1
    and -1): ``count + 2`` posed views."""
    turns = virtual_turns(count, angle_deg)
    surface = reference_surface(reference, max_points=None) if turns else None  # once for all
    return ([_turned(reference, surface, R) for R in turns]
            + [rolled_view(reference, k) for k in (1, -1)])
