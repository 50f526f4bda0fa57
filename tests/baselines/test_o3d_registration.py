import numpy as np

from coordar.baselines.o3d_registration import O3DRegistration
from coordar.geometry.transforms import rotation_angle
from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view


def test_baseline_recovers_known_pose_from_partial_views():
    mesh = asymmetric_object()
    ref = render_view(mesh, camera_pose_on_sphere(0, 35), shape=(180, 240))
    T_gt = camera_pose_on_sphere(25, 45, 0.45)
    query = render_view(mesh, T_gt, shape=(180, 240))
    est = O3DRegistration().estimate(query, ref)
    assert np.linalg.norm(est.T_cam_obj[:3, 3] - T_gt[:3, 3]) < 0.005
    assert np.rad2deg(rotation_angle(est.T_cam_obj, T_gt)) < 5.0
    assert est.inlier_ratio > 0.5
    assert est.reference_index == 0 and len(est.hypotheses) == 1
