"""The reorient task's geometry and success criterion on analytic cases, the place-pose
composition, the pose-error injection of the sensitivity study, and the CLI flags."""

import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.transforms import (
    axis_angle_to_matrix, invert, make_transform, random_rotation, rotation_angle,
)
from coordar_cli.graspkit_main import _reorient_config, build_parser, summary_markdown
from graspkit.sensitivity import (
    SensitivityConfig, perturb_pose, plot_sensitivity, random_unit, source_errors,
    source_median_errors,
)
from graspkit.tasks import (
    PoseError, ReorientConfig, mesh_symmetries, object_symmetries, place_pose, reorient_error,
    reorient_success, surface_centroid, target_pose,
)

Z = np.array([0.0, 0.0, 1.0])


def box_mesh(size, center=(0.0, 0.0, 0.0)):
    """A closed box surface (vertices (8, 3), faces (12, 3)) of ``size`` around ``center``."""
    h = np.asarray(size, dtype=np.float64) / 2
    v = np.array([(x, y, z) for x in (-1, 1) for y in (-1, 1) for z in (-1, 1)]) * h + center
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    faces = [f for a, b, c, d in quads for f in ((a, b, c), (a, c, d))]
    return v, np.array(faces)


def turned_about(T: np.ndarray, center_obj: np.ndarray, R_world: np.ndarray) -> np.ndarray:
    """``T`` rotated by ``R_world`` (world axes) about the world point of ``center_obj``."""
    c = T[:3, :3] @ center_obj + T[:3, 3]
    return make_transform(R_world, c - R_world @ c) @ T


@pytest.fixture
def target():
    rng = np.random.default_rng(4)
    return make_transform(random_rotation(rng), [0.1, -0.2, 0.03])


CENTER = np.array([0.01, -0.005, 0.02])


# --------------------------------------------------------------------------- the criterion
def test_an_exact_target_pose_succeeds(target):
    error = reorient_error(target, target, CENTER)
    assert error.position_m == pytest.approx(0.0, abs=1e-12)
    assert error.rotation_rad == pytest.approx(0.0, abs=1e-6)
    assert reorient_success(error)


def test_two_centimetres_off_fails_and_one_passes(target):
    for dx, ok in ((0.02, False), (0.01, True)):
        final = target.copy()
        final[:3, 3] += [dx, 0.0, 0.0]
        error = reorient_error(final, target, CENTER)
        assert error.position_cm == pytest.approx(100 * dx)
        assert error.planar_m == pytest.approx(dx)
        assert error.rotation_deg == pytest.approx(0.0, abs=1e-4)
        assert reorient_success(error) is ok


def test_position_is_measured_in_3d_at_the_centre(target):
    final = target.copy()
    final[:3, 3] += [0.0, 0.0, 0.016]  # lifted 1.6 cm: fails in 3D, none in the plane
    error = reorient_error(final, target, CENTER)
    assert error.planar_m == pytest.approx(0.0, abs=1e-12)
    assert not reorient_success(error)
    # A turn about the centre moves no centre, whatever the origin does.
    turned = turned_about(target, CENTER, axis_angle_to_matrix(Z, np.deg2rad(10)))
    assert reorient_error(turned, target, CENTER).position_m == pytest.approx(0.0, abs=1e-12)


def test_twenty_degrees_of_yaw_off_fails_and_ten_passes(target):
    for deg, ok in ((20.0, False), (10.0, True)):
        final = turned_about(target, CENTER, axis_angle_to_matrix(Z, np.deg2rad(deg)))
        error = reorient_error(final, target, CENTER)
        assert error.rotation_deg == pytest.approx(deg, abs=1e-4)
        assert error.position_m == pytest.approx(0.0, abs=1e-12)
        assert reorient_success(error) is ok


def test_tolerances_come_from_the_config(target):
    final = turned_about(target, CENTER, axis_angle_to_matrix(Z, np.deg2rad(20)))
    error = reorient_error(final, target, CENTER)
    assert not reorient_success(error, ReorientConfig())
    assert reorient_success(error, ReorientConfig(rotation_tol_deg=25.0))
    assert not reorient_success(PoseError(0.012, 0.012, 0.0), ReorientConfig(position_tol_m=0.01))


def test_config_refuses_bad_tolerances():
    with pytest.raises(InputError, match="position_tol_m"):
        ReorientConfig(position_tol_m=0.0)
    with pytest.raises(InputError, match="rotation_tol_deg"):
        ReorientConfig(rotation_tol_deg=-5.0)
    with pytest.raises(InputError, match="yaw_deg"):
        ReorientConfig(yaw_deg=(30.0, -30.0))


# ---------------------------------------------------------------------------- symmetries
def test_a_symmetric_box_turned_by_its_symmetry_succeeds(target):
    centre = np.array([0.01, 0.0, -0.02])
    v, f = box_mesh((0.09, 0.03, 0.018), centre)             # a jenga block, off the origin
    S = mesh_symmetries(v, f)
    assert len(S) == 4                                        # identity + 3 half turns
    np.testing.assert_allclose(surface_centroid(v, f), centre, atol=1e-12)
    for s in S:  # every symmetry fixes the centre
        np.testing.assert_allclose(s[:3, :3] @ centre + s[:3, 3], centre, atol=1e-12)
    half_turn = target @ S[1]
    assert reorient_success(reorient_error(half_turn, target, centre, S))
    plain = reorient_error(half_turn, target, centre)        # without the flag: a half turn
    assert plain.rotation_deg == pytest.approx(180.0, abs=1e-3)
    # A turn that is no symmetry still counts: 20 degrees about the box's long axis fails.
    off = target @ make_transform(axis_angle_to_matrix([1, 0, 0], np.deg2rad(20)),
                                  centre - axis_angle_to_matrix([1, 0, 0], np.deg2rad(20)) @ centre)
    assert reorient_error(off, target, centre, S).rotation_deg == pytest.approx(20.0, abs=1e-3)


def test_a_cube_has_the_24_rotations_and_a_quarter_turn_succeeds(target):
    v, f = box_mesh((0.03, 0.03, 0.03))
    S = mesh_symmetries(v, f)
    assert len(S) == 24
    quarter = target @ make_transform(axis_angle_to_matrix([0, 1, 0], np.pi / 2), np.zeros(3))
    assert reorient_error(quarter, target, np.zeros(3), S).rotation_deg == pytest.approx(
        0.0, abs=1e-3)
    # The block (three different sides) has no quarter-turn symmetry.
    block = mesh_symmetries(*box_mesh((0.09, 0.03, 0.018)))
    assert reorient_error(quarter, target, np.zeros(3), block).rotation_deg == pytest.approx(
        90.0, abs=1e-3)


def test_an_irregular_mesh_has_only_the_identity():
    v = np.array([[0, 0, 0], [0.05, 0, 0], [0, 0.03, 0], [0.01, 0.01, 0.02]], dtype=float)
    f = np.array([[0, 2, 1], [0, 1, 3], [1, 2, 3], [0, 3, 2]])
    S = mesh_symmetries(v, f)
    assert len(S) == 1 and np.allclose(S[0], np.eye(4))


def test_objects_not_flagged_symmetric_are_judged_without_symmetries():
    class Record:  # the two fields object_symmetries reads
        symmetric = False
        mesh_path = "/nonexistent.obj"

    S = object_symmetries(Record())
    assert len(S) == 1 and np.allclose(S[0], np.eye(4))


# ------------------------------------------------------------------ target and place poses
def test_target_pose_keeps_the_face_up_and_centres_over_the_spot():
    rng = np.random.default_rng(0)
    start = make_transform(random_rotation(rng), [0.02, 0.01, 0.04])
    T = target_pose(start, CENTER, [0.1, 0.25], np.deg2rad(70.0))
    centre = T[:3, :3] @ CENTER + T[:3, 3]
    start_centre = start[:3, :3] @ CENTER + start[:3, 3]
    np.testing.assert_allclose(centre, [0.1, 0.25, start_centre[2]], atol=1e-12)
    # The same face up: the world vertical in the object frame is unchanged.
    np.testing.assert_allclose(T[:3, :3].T @ Z, start[:3, :3].T @ Z, atol=1e-12)
    assert np.rad2deg(rotation_angle(start, T)) == pytest.approx(70.0)


def test_place_pose_lands_the_object_on_the_target_with_an_exact_estimate(target):
    rng = np.random.default_rng(1)
    T_world_obj = make_transform(random_rotation(rng), [0.0, 0.05, 0.03])
    T_world_grip = make_transform(random_rotation(rng), [0.01, 0.04, 0.08])
    T_grip_obj = invert(T_world_grip) @ T_world_obj          # held rigidly
    T_place = place_pose(target, T_world_obj, T_world_grip)
    np.testing.assert_allclose(T_place @ T_grip_obj, target, atol=1e-12)


def test_place_pose_is_off_by_exactly_the_yaw_error_of_the_estimate(target):
    rng = np.random.default_rng(2)
    T_world_obj = make_transform(random_rotation(rng), [0.0, 0.05, 0.03])
    T_world_grip = make_transform(random_rotation(rng), [0.01, 0.04, 0.08])
    T_grip_obj = invert(T_world_grip) @ T_world_obj
    for deg in (5.0, 20.0, 90.0):
        T_est = turned_about(T_world_obj, CENTER, axis_angle_to_matrix(Z, np.deg2rad(deg)))
        final = place_pose(target, T_est, T_world_grip) @ T_grip_obj
        error = reorient_error(final, target, CENTER)
        assert error.rotation_deg == pytest.approx(deg, abs=1e-6)
        assert error.position_m == pytest.approx(0.0, abs=1e-12)  # a turn about the centre
        assert reorient_success(error) is (deg <= 15.0)


def test_place_pose_refuses_a_non_rigid_transform(target):
    with pytest.raises(InputError, match="T_world_obj_est"):
        place_pose(target, np.diag([2.0, 1.0, 1.0, 1.0]), np.eye(4))


# -------------------------------------------------------------------------- error injection
@pytest.mark.parametrize("deg", [0.0, 7.5, 30.0, 90.0])
def test_injected_rotation_has_the_requested_angle(deg):
    rng = np.random.default_rng(int(deg * 10))
    T = make_transform(random_rotation(rng), [0.1, 0.0, 0.5])
    for _ in range(5):
        axis, direction = random_unit(rng), random_unit(rng)
        out = perturb_pose(T, np.deg2rad(deg), 0.012, axis, direction, CENTER)
        assert np.rad2deg(rotation_angle(T, out)) == pytest.approx(deg, abs=1e-5)
        moved = (out[:3, :3] @ CENTER + out[:3, 3]) - (T[:3, :3] @ CENTER + T[:3, 3])
        np.testing.assert_allclose(moved, 0.012 * direction, atol=1e-12)


def test_injection_refuses_bad_sizes():
    with pytest.raises(InputError, match="angle_rad"):
        perturb_pose(np.eye(4), -0.1, 0.0, Z, Z)
    with pytest.raises(InputError, match="axis_obj"):
        perturb_pose(np.eye(4), 0.1, 0.0, np.zeros(3), Z)


def test_sensitivity_bins_share_the_error_free_bin():
    cfg = SensitivityConfig(rotation_deg=(0.0, 20.0), translation_mm=(0.0, 10.0))
    assert cfg.bins() == [("rotation", 0.0, 0.0), ("rotation", 20.0, 0.0),
                          ("translation", 0.0, 10.0)]
    with pytest.raises(InputError, match="tasks"):
        SensitivityConfig(tasks=("pick", "juggle"))


def test_sensitivity_plot_is_written(tmp_path):
    rows = [{"task": t, "sweep": s, "rotation_deg": r, "translation_mm": d, "trials": 2,
             "success_rate": 100.0 - r}
            for t in ("pick", "reorient")
            for s, r, d in (("rotation", 0.0, 0.0), ("rotation", 45.0, 0.0),
                            ("translation", 0.0, 10.0))]
    trial_rows = [{"pose_source": "o3d", "rot_err_deg": e, "trans_err_mm": 3.0}
                  for e in (2.0, 4.0, 40.0)]
    rows_in = trial_rows + [{"pose_source": "gt", "rot_err_deg": 0.0},
                            {"pose_source": "o3d", "rot_err_deg": None, "trans_err_mm": None}]
    assert source_median_errors(rows_in) == {"o3d": (4.0, 3.0)}
    errors = source_errors(rows_in)
    assert errors == {"o3d": ([2.0, 4.0, 40.0], [3.0, 3.0, 3.0])}
    path = str(tmp_path / "s.png")
    plot_sensitivity({"rows": rows}, path, errors)
    with open(path, "rb") as f:
        assert f.read(8) == b"\x89PNG\r\n\x1a\n"


# ------------------------------------------------------------------------------------ CLI
def test_cli_maps_the_task_and_tolerances():
    args = build_parser().parse_args(
        ["trials", "--task", "reorient", "--sources", "gt,o3d", "--position-tol-m", "0.02",
         "--rotation-tol-deg", "10", "--out", "x"])
    assert args.task == "reorient" and args.pose_source == ["gt", "o3d"]
    cfg = _reorient_config(args)
    assert (cfg.position_tol_m, cfg.rotation_tol_deg) == (0.02, 10.0)
    default = build_parser().parse_args(["trials", "--out", "x"])
    assert default.task == "pick" and default.pose_source == ["gt"]
    assert _reorient_config(default) == ReorientConfig()


@pytest.mark.parametrize("argv", [
    ["trials", "--task", "juggle", "--out", "x"],
    ["trials", "--rotation-tol-deg", "-3", "--out", "x"],
    ["sensitivity", "--trials-per-bin", "0", "--out", "x"],
    ["sensitivity", "--rotation-bins-deg", "10,a", "--out", "x"],
])
def test_cli_refuses_bad_flags(argv):
    with pytest.raises(SystemExit):
        build_parser().parse_args(argv)


def test_cli_sensitivity_flags():
    args = build_parser().parse_args(
        ["sensitivity", "--tasks", "reorient", "--trials-per-bin", "6", "--rotation-bins-deg",
         "0,15,30", "--translation-bins-mm", "10", "--out", "x"])
    assert args.tasks == ["reorient"] and args.trials_per_bin == 6
    assert args.rotation_bins_deg == (0.0, 15.0, 30.0) and args.translation_bins_mm == (10.0,)


def test_markdown_shows_final_pose_errors_for_reorient():
    row = {"pose_source": "gt", "task": "reorient", "trials": 2, "success_rate": 50.0,
           "pick_rate": 100.0, "place_rate": 50.0, "failure_reasons": {"missed_target": 1},
           "mean_rot_err_deg": 0.0, "mean_trans_err_mm": 0.0, "mean_final_pos_err_cm": 0.75,
           "median_final_pos_err_cm": 0.5, "mean_final_rot_err_deg": 12.5,
           "median_final_rot_err_deg": 11.0, "s_per_trial": 3.0}
    cfg = {"task": "reorient", "objects": "test", "trials": 2, "refs": 8, "seed": 0,
           "no_depth_noise": False, "wall_s": 6.0,
           "reorient": {"position_tol_m": 0.015, "rotation_tol_deg": 15.0}}
    text = summary_markdown({"config": cfg, "rows": [row]})
    assert "0.75 / 0.50" in text and "12.5 / 11.0" in text and "missed_target: 1" in text
    assert "1.5 cm" in text and "15 degrees" in text
