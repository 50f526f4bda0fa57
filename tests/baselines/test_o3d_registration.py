import numpy as np

from coordar.baselines.o3d_registration import O3DRegistration, O3DRegistrationConfig
from coordar.geometry.camera import backproject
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


def test_baseline_pins_open3d_threads_for_the_call_and_restores_them(monkeypatch):
    import open3d as o3d

    import coordar.baselines.o3d_registration as module

    mesh = asymmetric_object()
    ref = render_view(mesh, camera_pose_on_sphere(0, 35), shape=(120, 160))
    query = render_view(mesh, camera_pose_on_sphere(20, 40, 0.45), shape=(120, 160))
    points_r, _ = backproject(ref.depth, ref.K, ref.mask)
    points_q, _ = backproject(query.depth, query.K, query.mask)
    threads_inside, register = [], module._register

    def spy(*args):
        threads_inside.append(o3d.utility.get_max_threads())
        return register(*args)

    monkeypatch.setattr(module, "_register", spy)
    before = o3d.utility.get_max_threads()
    o3d.utility.set_max_threads(2)
    try:
        T_a, fitness_a = module.register_points(points_q, points_r, 0.1)
        T_b, fitness_b = module.register_points(points_q, points_r, 0.1)
        module.register_points(points_q, points_r, 0.1, O3DRegistrationConfig(threads=None))
        after = o3d.utility.get_max_threads()
    finally:
        o3d.utility.set_max_threads(before)
    assert threads_inside == [1, 1, 2] and after == 2
    np.testing.assert_array_equal(T_a, T_b)
    assert fitness_a == fitness_b > 0.5
