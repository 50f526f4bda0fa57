import numpy as np
import pytest

from coordar.errors import DegenerateGeometryError, InputError
from coordar.geometry.transforms import (
    axis_angle_to_matrix, make_transform, random_rotation, rotation_angle, transform_points,
)
from coordar.pose.icp import NearestPointGrid, icp_refine_batch, surface_normals
from coordar.pose.ransac import RansacConfig, ransac_rigid, squared_residuals
from coordar.pose.umeyama import umeyama


def random_case(rng, n=200, extent=0.1):
    T = make_transform(random_rotation(rng), rng.normal(scale=0.3, size=3))
    src = rng.uniform(-extent, extent, size=(n, 3))
    return T, src, transform_points(T, src)


def test_umeyama_exact_recovery():
    rng = np.random.default_rng(0)
    for _ in range(10):
        T, src, dst = random_case(rng)
        np.testing.assert_allclose(umeyama(src, dst), T, atol=1e-9)


def test_umeyama_noise_within_1mm_half_degree():
    rng = np.random.default_rng(1)
    for _ in range(10):
        T, src, dst = random_case(rng, n=500)
        est = umeyama(src, dst + rng.normal(scale=0.002, size=dst.shape))
        assert np.linalg.norm(est[:3, 3] - T[:3, 3]) < 1e-3
        assert np.rad2deg(rotation_angle(est, T)) < 0.5


def test_umeyama_weights_ignore_zero_weight_outliers():
    rng = np.random.default_rng(2)
    T, src, dst = random_case(rng, n=100)
    dst[:30] += 1.0
    w = np.ones(100)
    w[:30] = 0.0
    np.testing.assert_allclose(umeyama(src, dst, w), T, atol=1e-9)


def test_umeyama_reflection_safe():
    rng = np.random.default_rng(3)
    src = rng.normal(size=(50, 3))
    dst = src * np.array([1, 1, -1])  # a mirror image: best proper rotation, never det -1
    R = umeyama(src, dst)[:3, :3]
    assert np.linalg.det(R) == pytest.approx(1.0)


def test_ransac_recovers_with_half_gross_outliers():
    rng = np.random.default_rng(4)
    for seed in range(5):
        T, src, dst = random_case(rng, n=400)
        dst = dst + rng.normal(scale=0.001, size=dst.shape)
        out = rng.choice(400, 200, replace=False)
        dst[out] = rng.uniform(-0.5, 0.5, size=(200, 3))
        res = ransac_rigid(src, dst, diameter=0.35, config=RansacConfig(seed=seed))
        assert np.linalg.norm(res.T_dst_src[:3, 3] - T[:3, 3]) < 2e-3
        assert np.rad2deg(rotation_angle(res.T_dst_src, T)) < 1.0
        assert 0.45 < res.inlier_ratio < 0.56
        truth = np.ones(400, bool)
        truth[out] = False
        assert (res.inliers == truth).mean() > 0.97


def test_ransac_deterministic_under_seed():
    rng = np.random.default_rng(5)
    T, src, dst = random_case(rng)
    dst[:80] += rng.normal(scale=0.2, size=(80, 3))
    a = ransac_rigid(src, dst, 0.3, RansacConfig(seed=7))
    b = ransac_rigid(src, dst, 0.3, RansacConfig(seed=7))
    np.testing.assert_array_equal(a.T_dst_src, b.T_dst_src)
    np.testing.assert_array_equal(a.inliers, b.inliers)


def test_squared_residuals_match_direct_evaluation():
    # camera-like coordinates (about 0.7 m away, a 10 cm object): the expanded square must not
    # lose the millimetre residuals that decide inliers to cancellation
    rng = np.random.default_rng(2)
    src = rng.uniform(-0.05, 0.05, size=(300, 3)) + [0.02, -0.01, 0.7]
    dst = rng.uniform(-0.05, 0.05, size=(300, 3)) + [-0.1, 0.03, 0.6]
    T = np.stack([make_transform(random_rotation(rng), rng.normal(scale=0.3, size=3))
                  for _ in range(17)])
    direct = np.stack([((transform_points(Tb, src) - dst) ** 2).sum(axis=1) for Tb in T], axis=1)
    got = squared_residuals(T, src, dst)
    assert got.shape == (300, 17)
    np.testing.assert_allclose(got, direct, rtol=0, atol=1e-14)
    # an exact hypothesis scores zero everywhere
    T_true, src_c, dst_c = random_case(rng)
    assert squared_residuals(T_true[None], src_c, dst_c).max() < 1e-15  # below (0.1 um)^2


def test_degenerate_inputs_raise():
    with pytest.raises(DegenerateGeometryError, match="at least 3"):
        umeyama(np.zeros((2, 3)), np.zeros((2, 3)))
    line = np.outer(np.linspace(0, 1, 10), [1.0, 2.0, 3.0])
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        umeyama(line, line)
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        ransac_rigid(line, line, diameter=1.0)
    with pytest.raises(InputError, match="shapes differ"):
        umeyama(np.zeros((5, 3)), np.zeros((4, 3)))
    with pytest.raises(InputError, match="diameter"):
        ransac_rigid(np.eye(3), np.eye(3), diameter=0.0)
    assert issubclass(DegenerateGeometryError, ValueError)


def _open3d_icp(src, dst, T_init, diameter, dst_normals):
    """Open3D's point-to-plane ICP, the reference the batched ICP is checked against."""
    import open3d as o3d

    pcd_src = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(src))
    pcd_dst = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(dst))
    pcd_dst.normals = o3d.utility.Vector3dVector(dst_normals)
    return np.asarray(o3d.pipelines.registration.registration_icp(
        pcd_src, pcd_dst, 0.05 * diameter, T_init,
        o3d.pipelines.registration.TransformationEstimationPointToPlane(),
        o3d.pipelines.registration.ICPConvergenceCriteria(max_iteration=30)).transformation)


def test_icp_refines_small_offset_and_normals_turn_with_their_points():
    rng = np.random.default_rng(6)
    # points on a bumpy surface patch so point-to-plane has a unique optimum
    u, v = rng.uniform(-0.05, 0.05, (2, 2000))
    dst = np.column_stack([u, v, 0.02 * np.sin(40 * u) * np.cos(30 * v)])
    T = make_transform(axis_angle_to_matrix([0.3, -0.2, 1.0], np.deg2rad(2.0)),
                       [0.003, -0.002, 0.001])
    src = transform_points(np.linalg.inv(T), dst)  # src mapped by T lands on dst
    normals = surface_normals(dst, 0.14)
    assert np.allclose(np.linalg.norm(normals, axis=1), 1.0)
    assert np.abs(normals[:, 2]).mean() > 0.7  # a gently bumpy patch in the z = 0 plane
    T_est = icp_refine_batch(src, dst, normals, np.eye(4)[None], 0.14)[0]
    assert np.linalg.norm(T_est[:3, 3] - T[:3, 3]) < 5e-4
    assert np.rad2deg(rotation_angle(T_est, T)) < 0.2
    # normals estimated once and turned with their points give the same answer
    R = axis_angle_to_matrix([1.0, 2.0, -0.5], 0.8)
    moved = make_transform(R, [0.1, 0.0, 0.3])
    T_moved = icp_refine_batch(src, transform_points(moved, dst), normals @ R.T, moved[None],
                               0.14)[0]
    assert np.rad2deg(rotation_angle(T_moved, moved @ T)) < 0.05
    assert np.linalg.norm(T_moved[:3, 3] - (moved @ T)[:3, 3]) < 1e-4


def bumpy_patch(rng, n=2000):
    """Points on a bumpy surface patch: point-to-plane ICP has a unique optimum on it."""
    u, v = rng.uniform(-0.05, 0.05, (2, n))
    return np.column_stack([u, v, 0.02 * np.sin(40 * u) * np.cos(30 * v)])


def test_nearest_point_grid_finds_a_point_within_half_a_cell_diagonal():
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(7)
    cloud = bumpy_patch(rng, 3000)
    grid = NearestPointGrid(cloud, cell_m=0.004, margin_m=0.01)
    query = rng.uniform(cloud.min(axis=0) - 0.009, cloud.max(axis=0) + 0.009, (5000, 3))
    index, inside = grid.lookup(query)
    true_distance = cKDTree(cloud).query(query)[0]
    # every point within the margin of the cloud finds one; those that find none are far
    assert inside[true_distance < 0.01].all() and (true_distance[~inside] > 0.01).all()
    assert 0.3 < inside.mean() < 1.0  # both kinds are really there
    found = np.linalg.norm(query - cloud[index], axis=1)[inside]
    # the point nearest the cell centre is at most a cell diagonal further than the nearest
    assert np.all(found <= true_distance[inside] + np.sqrt(3) * 0.004 + 1e-12)
    assert np.mean(found - true_distance[inside]) < 0.1 * 0.004  # and on average far closer
    # each point finds the cloud point nearest its cell's centre, as a search from there does
    centre = grid.origin + grid.cell_m * (np.floor((query - grid.origin) / grid.cell_m) + 0.5)
    distance, nearest = cKDTree(cloud).query(centre)
    np.testing.assert_array_equal(inside, distance <= grid.reach)
    np.testing.assert_array_equal(index[inside], nearest[inside])
    # cells are filled as lookups reach them, and a second lookup reads the same table
    assert 0 < np.count_nonzero(grid.nearest != grid._UNKNOWN) < grid.nearest.size
    again, inside_again = grid.lookup(query)
    np.testing.assert_array_equal(again, index)
    np.testing.assert_array_equal(inside_again, inside)
    _, inside = grid.lookup(np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 0.0]]))
    assert inside.tolist() == [False, True]
    # a stray point a metre away coarsens the cells instead of filling the memory
    stray = NearestPointGrid(np.vstack([cloud, [[1.0, 0.8, 0.5]]]), cell_m=0.004, margin_m=0.01,
                             max_cells=100_000)
    assert np.prod(stray.shape) <= 100_000 and stray.cell_m > 0.004
    index, inside = stray.lookup(query)
    assert inside[true_distance < 0.01].all()
    found = np.linalg.norm(query - stray.points[index], axis=1)[inside]
    assert np.all(found <= true_distance[inside] + np.sqrt(3) * stray.cell_m + 1e-12)


def test_batched_icp_recovers_many_offsets_like_open3d():
    rng = np.random.default_rng(8)
    dst = bumpy_patch(rng)
    normals = surface_normals(dst, 0.14)
    truths = np.array([make_transform(axis_angle_to_matrix(rng.normal(size=3),
                                                           np.deg2rad(rng.uniform(0.5, 3))),
                                      rng.uniform(-0.003, 0.003, 3)) for _ in range(6)])
    src = bumpy_patch(rng)  # other samples of the same surface
    # start every pose at the identity with src placed so that truth_i maps it onto dst
    refined = [icp_refine_batch(transform_points(np.linalg.inv(T), src), dst, normals,
                                np.eye(4)[None], 0.14)[0] for T in truths[:2]]
    for T, T_est in zip(truths[:2], refined):
        assert np.linalg.norm(T_est[:3, 3] - T[:3, 3]) < 5e-4
        assert np.rad2deg(rotation_angle(T_est, T)) < 0.2
    # one source, many starts near the answer: all end where Open3D's ICP ends
    answer = truths[0]
    src0 = transform_points(np.linalg.inv(answer), src)
    starts = np.array([answer @ T for T in truths[1:]])
    batch = icp_refine_batch(src0, dst, normals, starts, 0.14)
    assert batch.shape == (5, 4, 4)
    for start, T_est in zip(starts, batch):
        T_o3d = _open3d_icp(src0, dst, start, 0.14, normals)
        assert np.rad2deg(rotation_angle(T_est, T_o3d)) < 0.1
        assert np.linalg.norm(T_est[:3, 3] - T_o3d[:3, 3]) < 3e-4
        assert np.rad2deg(rotation_angle(T_est, answer)) < 0.2
    with pytest.raises(InputError, match="dst_normals"):
        icp_refine_batch(src0, dst, normals[:10], starts, 0.14)
    with pytest.raises(InputError, match="T_dst_src_inits"):
        icp_refine_batch(src0, dst, normals, np.eye(3), 0.14)
    assert icp_refine_batch(src0, dst, normals, np.zeros((0, 4, 4)), 0.14).shape == (0, 4, 4)


def test_gt_roc_recovers_query_pose():
    from coordar.geometry.roc import query_roc_map, reference_roc_map
    from coordar.geometry.transforms import invert as inv
    from coordar.pose.roc_solver import solve_pose_from_roc
    from tests.synthetic import asymmetric_object, camera_pose_on_sphere, render_view

    mesh = asymmetric_object()
    ref = render_view(mesh, camera_pose_on_sphere(0, 30))
    T_q = camera_pose_on_sphere(40, 50, 0.45)
    qry = render_view(mesh, T_q)
    _, _, frame = reference_roc_map(ref.depth, ref.mask, ref.K)
    roc, valid = query_roc_map(qry.depth, qry.mask, qry.K, ref.T_cam_obj @ inv(T_q), frame)
    sol = solve_pose_from_roc(roc, valid, qry.depth, qry.K, frame, ref.T_cam_obj)
    np.testing.assert_allclose(sol.T_query_obj, T_q, atol=1e-5)
    assert sol.inlier_ratio == pytest.approx(1.0)
