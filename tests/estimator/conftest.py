"""Shared fixtures of the estimator tests."""

import pytest

from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view


@pytest.fixture(scope="module")
def views():
    """Three posed references of an asymmetric object, a query, and its true ``T_cam_obj``."""
    mesh = asymmetric_object()
    refs = [render_view(mesh, camera_pose_on_sphere(az, 35)) for az in (0, 120, 240)]
    T_gt = camera_pose_on_sphere(30, 45, 0.45)
    return refs, render_view(mesh, T_gt), T_gt
