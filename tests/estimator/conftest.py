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


@pytest.fixture
def served():
    """``served(preds, refs)``: a stand-in for ``PoseEstimator.predict`` that returns, for the
    views or crops of each call, the edited predictions ``preds`` made for ``refs`` (matched by
    the object pose a view and its crop carry, since a staged search asks for a few references
    at a time, cropped)."""
    def make(preds, refs):
        by_pose = {r.T_cam_obj.tobytes(): p for r, p in zip(refs, preds)}
        return lambda query, views, **_: [by_pose[v.T_cam_obj.tobytes()] for v in views]
    return make
