from dataclasses import replace

import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.camera import backproject
from coordar.geometry.transforms import (
    axis_angle_to_matrix, invert, make_transform, rotation_angle, transform_points,
)
from coordar.views.virtual import rolled_view, turned_view, virtual_references
from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view


@pytest.fixture(scope="module")
def reference():
    # the object spans about 150 px, as in the benchmark's images
    K = np.array([[600.0, 0, 159.5], [0, 600.0, 119.5], [0, 0, 1]])
    return render_view(asymmetric_object(), camera_pose_on_sphere(30, 35), K=K, shape=(240, 320))


def test_no_turn_gives_back_the_reference(reference):
    view = turned_view(reference, np.eye(3), splat_px=0, fill_px=0)  # one pixel per point
    np.testing.assert_allclose(view.T_cam_obj, reference.T_cam_obj, atol=1e-12)
    np.testing.assert_array_equal(view.mask, reference.mask & (reference.depth > 0))
    np.testing.assert_allclose(view.depth[view.mask], reference.depth[view.mask], atol=1e-6)
    np.testing.assert_array_equal(view.rgb[view.mask], reference.rgb[view.mask])
    # the default splat draws each point over its neighbours too: nearly the same picture
    splatted = turned_view(reference, np.eye(3))
    both = splatted.mask & reference.mask
    assert both.sum() / reference.mask.sum() > 0.99
    assert np.median(np.abs(splatted.depth[both] - reference.depth[both])) < 1e-3


def test_a_turned_view_matches_a_true_render_from_that_camera(reference):
    mesh = asymmetric_object()
    R = axis_angle_to_matrix([1.0, 0.0, 0.0], np.deg2rad(30))
    view = turned_view(reference, R)
    assert np.degrees(rotation_angle(view.T_cam_obj, reference.T_cam_obj)) == pytest.approx(30)
    truth = render_view(mesh, view.T_cam_obj, K=view.K, shape=view.shape)
    both = view.mask & truth.mask
    # what the reference saw lands where the true camera sees the object (but for the outline,
    # which the splat grows by a pixel), at the same depth ...
    assert both.sum() / view.mask.sum() > 0.93
    assert np.median(np.abs(view.depth[both] - truth.depth[both])) < 1e-3
    # ... and covers most of it (the rest was hidden from the reference)
    assert both.sum() / truth.mask.sum() > 0.6


def test_virtual_references_spread_around_the_viewing_direction(reference):
    views = virtual_references(reference, 4, angle_deg=40)[:4]  # the two rolled ones after
    for v in views:
        assert np.degrees(rotation_angle(v.T_cam_obj, reference.T_cam_obj)) == pytest.approx(40)
    # opposite turns are 80 degrees apart
    assert np.degrees(rotation_angle(views[0].T_cam_obj, views[2].T_cam_obj)) == pytest.approx(80)
    assert len(virtual_references(reference, 0)) == 2  # the rolled ones alone
    with pytest.raises(InputError, match="count"):
        virtual_references(reference, -1)
    with pytest.raises(InputError, match="angle_deg"):
        virtual_references(reference, 2, angle_deg=0)


def test_rolled_views_turn_the_image_about_the_viewing_direction(reference):
    views = virtual_references(reference, 2, angle_deg=40)
    assert len(views) == 4
    for view, turns in zip(views[2:], (1, -1)):
        # T_vcam_cam = T_vcam_obj T_cam_obj^-1 is a quarter turn about the optical axis
        R_vcam_cam = view.T_cam_obj[:3, :3] @ reference.T_cam_obj[:3, :3].T
        np.testing.assert_allclose(R_vcam_cam, axis_angle_to_matrix([0, 0, 1], -turns * np.pi / 2),
                                   atol=1e-12)
        np.testing.assert_allclose(view.T_cam_obj[:3, 3], R_vcam_cam @ reference.T_cam_obj[:3, 3],
                                   atol=1e-12)
        # nothing rendered: the same pixels, turned
        assert view.shape == reference.shape[::-1]
        np.testing.assert_array_equal(view.depth, np.rot90(reference.depth, turns))
        np.testing.assert_array_equal(view.rgb, np.rot90(reference.rgb, turns))
        # every pixel's point, back-projected with the turned K and pose, is where it was on
        # the object
        pts = [transform_points(invert(v.T_cam_obj), backproject(v.depth, v.K, v.mask)[0])
               for v in (reference, view)]
        np.testing.assert_allclose(np.sort(pts[1], axis=0), np.sort(pts[0], axis=0), atol=1e-6)
    np.testing.assert_array_equal(rolled_view(reference, 4).depth, reference.depth)
    assert rolled_view(reference, -1).K.tolist() == rolled_view(reference, 3).K.tolist()
    unposed = rolled_view(replace(reference, T_cam_obj=None), 1)
    assert unposed.T_cam_obj is None and unposed.shape == (320, 240)


@pytest.mark.parametrize("shift_px", [0.0, 150.0])  # in the image; over its right edge
def test_surface_view_renders_only_its_box_and_gives_the_full_frame_picture(reference, shift_px):
    from coordar.selection.surface import reference_surface
    from coordar.views.virtual import splat_and_fill, surface_view

    points_obj, colors = reference_surface(reference, max_points=None)
    K = reference.K.copy()
    K[0, 2] += shift_px
    T = reference.T_cam_obj @ make_transform(axis_angle_to_matrix([0.0, 1.0, 0.0], 0.6),
                                             np.zeros(3))
    view = surface_view(points_obj, colors, T, K, reference.shape)
    # the same splats and fills over the whole frame
    tol = 0.05 * float(np.linalg.norm(points_obj.max(axis=0) - points_obj.min(axis=0)))
    depth, image = splat_and_fill(transform_points(T, points_obj), colors, K, reference.shape, tol)
    rgb = np.clip(np.rint(image * 255.0), 0, 255).astype(np.uint8)
    assert 0 < view.mask.sum() < view.mask.size // 4
    if shift_px:
        assert view.mask[:, -1].any()  # cut by the image's edge
    np.testing.assert_array_equal(view.depth, depth)
    np.testing.assert_array_equal(view.rgb, rgb)
    np.testing.assert_array_equal(view.mask, depth > 0)

