import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.camera import backproject, project
from coordar.geometry.crop import crop_affine, crop_intrinsics, square_box_from_mask, warp_image
from coordar.geometry.roc import (
    ROC_BACKGROUND, RocFrame, estimate_diameter, query_roc_map, reference_roc_map,
)
from coordar.geometry.transforms import invert, make_transform, axis_angle_to_matrix
from coordar.views.crops import zoom_in
from coordar.types import RGBDView

K = np.array([[200.0, 0, 63.5], [0, 200.0, 47.5], [0, 0, 1]])


def sphere_depth(center, radius, K, shape=(96, 128)):
    """Analytic z-depth of the front surface of a sphere (camera frame)."""
    H, W = shape
    v, u = np.mgrid[0:H, 0:W].astype(np.float64)
    rays = np.stack([(u - K[0, 2]) / K[0, 0], (v - K[1, 2]) / K[1, 1], np.ones_like(u)], -1)
    c = np.asarray(center)
    a = (rays ** 2).sum(-1)
    b = -2 * (rays @ c)
    cc = c @ c - radius ** 2
    disc = b ** 2 - 4 * a * cc
    t = (-b - np.sqrt(np.maximum(disc, 0))) / (2 * a)
    depth = np.where(disc > 0, t, 0.0).astype(np.float32)
    return depth, depth > 0


def test_diameter_estimate_matches_formula_on_sphere():
    depth, mask = sphere_depth([0, 0, 1.0], 0.1, K)
    d = estimate_diameter(depth, mask, K)
    # the estimate uses the box diagonal: sqrt(2) x the apparent width (~0.2 m at 1 m)
    assert d == pytest.approx(np.sqrt(2) * 0.2, rel=0.08)


def test_reference_roc_inverse_maps_back_to_camera_points():
    depth, mask = sphere_depth([0.02, -0.01, 0.9], 0.08, K)
    roc, valid, frame = reference_roc_map(depth, mask, K)
    points, pixels = backproject(depth, K, mask)
    np.testing.assert_allclose(frame.from_roc(roc[pixels[:, 1], pixels[:, 0]]), points, atol=1e-5)
    assert np.all(roc[~valid] == ROC_BACKGROUND)
    inside = roc[valid]
    assert inside.min() > -0.1 and inside.max() < 1.1  # normalised roughly into [0, 1]


def test_query_roc_equals_reference_frame_coordinates():
    # object = sphere at origin of the object frame; two cameras looking at it
    T_ref_obj = make_transform(np.eye(3), [0, 0, 1.0])
    R = axis_angle_to_matrix([0, 1, 0], 0.4)
    T_query_obj = make_transform(R, [0.0, 0.0, 1.1])
    depth_r, mask_r = sphere_depth(T_ref_obj[:3, 3], 0.1, K)
    depth_q, mask_q = sphere_depth(T_query_obj[:3, 3], 0.1, K)
    _, _, frame = reference_roc_map(depth_r, mask_r, K)
    T_ref_query = T_ref_obj @ invert(T_query_obj)
    roc_q, valid_q = query_roc_map(depth_q, mask_q, K, T_ref_query, frame)
    pts_q, pix = backproject(depth_q, K, mask_q)
    pts_ref = frame.from_roc(roc_q[pix[:, 1], pix[:, 0]])
    # points lie on the sphere surface in the reference camera (centre T_ref_obj t)
    np.testing.assert_allclose(np.linalg.norm(pts_ref - T_ref_obj[:3, 3], axis=1), 0.1, atol=1e-4)


def test_crop_intrinsics_exact_projection():
    depth, mask = sphere_depth([0.05, 0.02, 0.8], 0.06, K)
    box = square_box_from_mask(mask, padding=1.3)
    A = crop_affine(box, 64)
    K_crop = crop_intrinsics(K, A)
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(-0.1, 0.1, 20), rng.uniform(-0.1, 0.1, 20),
                           rng.uniform(0.6, 1.0, 20)])
    uv_full, _ = project(pts, K)
    uv_crop, _ = project(pts, K_crop)
    mapped = (A @ np.column_stack([uv_full, np.ones(20)]).T).T[:, :2]
    np.testing.assert_allclose(uv_crop, mapped, atol=1e-9)


def test_crop_depth_is_nearest_and_consistent_with_K():
    depth, mask = sphere_depth([0.05, 0.02, 0.8], 0.06, K)
    view = RGBDView(rgb=np.zeros(depth.shape + (3,), np.uint8), depth=depth, mask=mask, K=K)
    crop = zoom_in(view, size=64, padding=1.3)
    # every cropped depth value exists in the source (nearest neighbour, never interpolated)
    src_values = set(np.unique(depth).tolist())
    assert set(np.unique(crop.depth).tolist()) <= src_values
    # cropped pixels back-project onto the same sphere
    pts, _ = backproject(crop.depth, crop.K, crop.mask)
    radial = np.linalg.norm(pts - [0.05, 0.02, 0.8], axis=1)
    assert np.abs(radial - 0.06).max() < 0.004  # within ~half a source pixel of surface


def test_square_box_padding():
    mask = np.zeros((50, 50), bool)
    mask[10:20, 5:45] = True
    box = square_box_from_mask(mask, padding=1.5)
    assert box.size == pytest.approx(60.0)
    assert box.x0 + box.size / 2 == pytest.approx(24.5)
    with pytest.raises(InputError, match="padding"):
        square_box_from_mask(mask, padding=0.5)


def test_warp_bool_stays_bool():
    mask = np.zeros((20, 20), bool)
    mask[5:10, 5:10] = True
    out = warp_image(mask, crop_affine(square_box_from_mask(mask), 16), 16, nearest=True)
    assert out.dtype == bool and out.any()
