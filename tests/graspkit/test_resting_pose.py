"""A second resting pose: the grasp links the two placements of the object frame (a known pose
recovered through the composition), the registration refines a perturbed link and rejects a
wrong one, the turned placement puts the object down on a face, and a box onboarded over two
resting poses has every view posed in the first pass's frame."""

import json
import os

import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.transforms import (
    axis_angle_to_matrix, invert, make_transform, random_rotation, rotation_angle,
    transform_points,
)
from graspkit.onboard import (
    ONBOARDING_JSON, OnboardConfig, SimWristCamera, WristCamera, load_onboarding, onboard,
    save_onboarding,
)
from graspkit.resting_pose import (
    LinkConfig, TurnOverConfig, free_space_fraction, link_frames, refine_link, support_margin,
    turned_placement,
)
from sim_scenes.camera import render
from tests.graspkit.conftest import BoxWorld, body_pose, reference_views

HALF = (0.03, 0.02, 0.012)  # a box with three different sides: no 90-degree symmetry


def _rigid(rng, scale=0.3):
    return make_transform(random_rotation(rng), rng.uniform(-scale, scale, 3))


def test_convention_link_carries_the_object_with_the_hand():
    rng = np.random.default_rng(3)
    T_base_obj = _rigid(rng)
    T_base_hand_closed = _rigid(rng)
    T_move = _rigid(rng)                                      # the hand's motion, base frame
    T_base_hand_released = T_move @ T_base_hand_closed
    linked = link_frames(T_base_hand_closed, T_base_hand_released, T_base_obj)
    np.testing.assert_allclose(linked, T_move @ T_base_obj, atol=1e-12)
    # the object's pose in the hand is the same before and after
    np.testing.assert_allclose(invert(T_base_hand_released) @ linked,
                               invert(T_base_hand_closed) @ T_base_obj, atol=1e-12)


def test_link_of_a_hand_that_did_not_move_is_the_identity():
    rng = np.random.default_rng(4)
    T_base_obj, T_hand = _rigid(rng), _rigid(rng)
    np.testing.assert_allclose(link_frames(T_hand, T_hand, T_base_obj), T_base_obj, atol=1e-12)


@pytest.mark.parametrize("name", ["T_base_hand_closed", "T_base_hand_released", "T_base_obj"])
def test_link_refuses_non_rigid_transforms(name):
    args = {"T_base_hand_closed": np.eye(4), "T_base_hand_released": np.eye(4),
            "T_base_obj": np.eye(4)}
    args[name] = np.diag([2.0, 1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match=name):
        link_frames(**args)
    args[name] = np.eye(3)
    with pytest.raises(ValueError, match=name):
        link_frames(**args)


def _box_points(half, n=6):
    g = [np.linspace(-h, h, n) for h in half]
    pts = np.array([[x, y, z] for x in g[0] for y in g[1] for z in g[2]])
    on_surface = np.any(np.isclose(np.abs(pts), half), axis=1)
    return pts[on_surface]


def test_turned_placement_puts_the_object_on_the_table_turned_about_the_closing_axis():
    points = _box_points(HALF) + [0.4, 0.1, HALF[2]]          # resting on z = 0
    # a grasp approaching 45 degrees from straight down, closing along world y
    R = axis_angle_to_matrix(np.array([0.0, 1.0, 0.0]), np.deg2rad(45.0)) @ np.diag(
        [-1.0, 1.0, -1.0])
    T_grip = make_transform(R, [0.4, 0.1, HALF[2]])
    T_place, T_move = turned_placement(T_grip, points, np.pi / 2, 0.0)
    moved = transform_points(T_move, points)
    assert moved[:, 2].min() == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_allclose(0.5 * (moved.min(0) + moved.max(0))[:2],
                               0.5 * (points.min(0) + points.max(0))[:2], atol=1e-12)
    np.testing.assert_allclose(T_place[:3, 1], T_grip[:3, 1], atol=1e-12)  # the turn axis
    assert np.degrees(rotation_angle(T_place, T_grip)) == pytest.approx(90.0, abs=1e-9)
    # turned the way that keeps the approach pointing down: 45 degrees to the other side
    assert -T_place[2, 2] == pytest.approx(np.cos(np.deg2rad(45.0)), abs=1e-9)
    np.testing.assert_allclose(T_place, T_move @ T_grip, atol=1e-12)
    # turned about y, the box's x side is now upright
    assert np.ptp(moved[:, 2]) == pytest.approx(2 * HALF[0], abs=1e-9)


def test_turned_placement_refuses_bad_inputs():
    points = _box_points(HALF)
    with pytest.raises(InputError, match="closing axis is vertical"):
        turned_placement(make_transform(axis_angle_to_matrix(np.array([1.0, 0, 0]), np.pi / 2),
                                        [0, 0, 0]), points, np.pi / 2, 0.0)
    with pytest.raises(InputError, match="angle_rad"):
        turned_placement(np.eye(4), points, 0.0, 0.0)
    with pytest.raises(InputError, match="points_world"):
        turned_placement(np.eye(4), points[:, :2], np.pi / 2, 0.0)


def test_support_margin_of_a_standing_box_is_its_half_width_and_a_box_on_an_edge_tips():
    points = _box_points(HALF, n=11) + [0.0, 0.0, HALF[2]]
    assert support_margin(points) == pytest.approx(min(HALF[:2]), abs=1e-9)
    on_edge = transform_points(make_transform(axis_angle_to_matrix(
        np.array([1.0, 0.0, 0.0]), np.deg2rad(30.0)), [0, 0, 0]), points)
    assert support_margin(on_edge) < -0.005                    # on an edge, it tips
    on_line = transform_points(make_transform(axis_angle_to_matrix(
        np.array([1.0, 0.0, 0.0]), np.deg2rad(45.0)), [0, 0, 0]), points)
    assert support_margin(on_line, contact_m=0.0005) == float("-inf")  # one edge: it rolls
    with pytest.raises(InputError, match="points"):
        support_margin(points[:2])


def _views_of_box():
    """Eight posed views of a box alone (object frame = box centre)."""
    return reference_views(HALF, k=8, size=96)


def test_free_space_is_zero_for_the_views_own_points_and_one_in_front_of_them():
    views = _views_of_box()
    own = np.concatenate([transform_points(invert(v.T_cam_obj),
                                           _cam_points(v)) for v in views[:2]])
    assert free_space_fraction(own, views[:2], 0.003) < 0.02
    # the first view's points pulled 2 cm toward its camera float in front of its surface
    own = transform_points(invert(views[0].T_cam_obj), _cam_points(views[0]))
    toward = invert(views[0].T_cam_obj)[:3, 3]
    pulled = own + 0.02 * (toward - own) / np.linalg.norm(toward - own, axis=1, keepdims=True)
    assert free_space_fraction(pulled, views[:1], 0.003) > 0.9
    with pytest.raises(InputError, match="tolerance_m"):
        free_space_fraction(own, views[:1], 0.0)


def _cam_points(view):
    from coordar.geometry.camera import backproject
    return backproject(view.depth, view.K, view.mask)[0]


def test_refine_link_recovers_a_known_link_error():
    views = _views_of_box()
    first, second = views[::2], views[1::2]
    C = make_transform(axis_angle_to_matrix(np.array([0.3, -0.5, 0.8]), np.deg2rad(10.0)),
                       [0.004, -0.003, 0.002])
    # the second pass posed through a link that is off by C
    second_kin = [v.__class__(v.rgb, v.depth, v.mask, v.K, T_cam_obj=v.T_cam_obj @ C,
                              T_world_cam=v.T_world_cam) for v in second]
    fit = refine_link(first, second_kin, diameter_m=2 * float(np.linalg.norm(HALF)))
    assert fit.accepted, fit.reason
    assert np.degrees(rotation_angle(fit.T_obj_kin, C)) < 1.0
    assert np.linalg.norm(fit.T_obj_kin[:3, 3] - C[:3, 3]) < 0.001
    assert fit.overlap > 0.5 and fit.free_space < 0.1


def test_refine_link_rejects_a_link_it_cannot_bring_onto_the_first_pass():
    views = _views_of_box()
    first, second = views[::2], views[1::2]
    # the object moved 15 cm away from where the link says (e.g. it fell off the fingers)
    C = make_transform(np.eye(3), [0.15, 0.0, 0.0])
    second_kin = [v.__class__(v.rgb, v.depth, v.mask, v.K, T_cam_obj=v.T_cam_obj @ C,
                              T_world_cam=v.T_world_cam) for v in second]
    fit = refine_link(first, second_kin, diameter_m=2 * float(np.linalg.norm(HALF)))
    assert not fit.accepted and "overlap" in fit.reason
    # another object altogether: a box of other proportions
    other = reference_views((0.045, 0.01, 0.02), k=8, size=96)[1::2]
    fit = refine_link(first, other, diameter_m=2 * float(np.linalg.norm(HALF)))
    assert not fit.accepted, (fit.overlap, fit.free_space)


def test_bad_link_and_turn_settings_refused():
    with pytest.raises(InputError, match="min_overlap"):
        LinkConfig(min_overlap=1.5)
    with pytest.raises(InputError, match="icp_distance_fractions"):
        LinkConfig(icp_distance_fractions=())
    with pytest.raises(InputError, match="angles_deg"):
        TurnOverConfig(angles_deg=())
    with pytest.raises(InputError, match="grasp_tilt_deg"):
        TurnOverConfig(grasp_tilt_deg=(50.0, 30.0))
    with pytest.raises(InputError, match="resting_poses"):
        OnboardConfig(resting_poses=3)
    with pytest.raises(InputError, match="views"):
        OnboardConfig(views=1, candidates=12, resting_poses=2)
    with pytest.raises(InputError, match="diameter_m"):
        refine_link(_views_of_box()[:1], _views_of_box()[:1], 0.0)


class _Scene:
    def __init__(self, world):
        self.world = world

    def render(self, T_world_cam, K, width, height):
        return render(self.world.client, T_world_cam, K, width, height)


CAMERA = WristCamera(width=160, height=120)


@pytest.fixture(scope="module")
def two_poses():
    """A box onboarded over two resting poses; its true poses alongside."""
    world = BoxWorld(half_extents=(0.025, 0.02, 0.03), xy=(0.02, -0.03), yaw=0.4)
    try:
        T_world_box_1 = body_pose(world.client, world.box)
        sensor = SimWristCamera(_Scene(world), world.robot, world.box, CAMERA)
        search = invert(world.robot.T_world_base) @ np.array([0.0, 0.0, 0.0, 1.0])
        result = onboard(world.robot, sensor, search[:3], [world.table, world.box],
                         config=OnboardConfig(views=4, candidates=12, resting_poses=2),
                         camera=CAMERA, object_body=world.box)
        yield result, T_world_box_1, body_pose(world.client, world.box)
    finally:
        world.close()


def test_onboarding_without_the_object_body_refused(box_world):
    with pytest.raises(InputError, match="object_body"):
        onboard(box_world.robot, None, np.zeros(3), [box_world.table],
                config=OnboardConfig(views=4, candidates=12, resting_poses=2))


def test_two_resting_poses_pose_every_view_in_the_first_frame(two_poses):
    result, T_world_box_1, T_world_box_2 = two_poses
    assert result.view_pass == [0, 0, 1, 1], result.resting_poses
    second = result.resting_poses[1]
    assert second["status"] == "linked" and second["link"]["fit"]["accepted"]
    T_box_obj = invert(T_world_box_1) @ result.T_world_obj          # truth, evaluation only
    # the box was turned onto another face: the frames of the two passes differ a lot
    assert np.degrees(rotation_angle(T_world_box_1, T_world_box_2)) > 45.0
    for view, p in zip(result.views, result.view_pass):
        T_world_box = T_world_box_1 if p == 0 else T_world_box_2
        T_cam_obj_true = invert(view.T_world_cam) @ T_world_box @ T_box_obj
        assert np.degrees(rotation_angle(view.T_cam_obj, T_cam_obj_true)) < 2.0
        assert np.linalg.norm(view.T_cam_obj[:3, 3] - T_cam_obj_true[:3, 3]) < 0.003


def test_two_pose_set_round_trips_and_an_old_set_loads_as_one_pose(two_poses, tmp_path):
    result = two_poses[0]
    path = save_onboarding(result, tmp_path / "two")
    back = load_onboarding(tmp_path / "two")
    assert back.view_pass == result.view_pass
    assert back.resting_poses[1]["status"] == "linked"
    np.testing.assert_allclose(back.views[3].T_cam_obj, result.views[3].T_cam_obj, atol=1e-9)
    with open(path) as f:
        meta = json.load(f)
    del meta["view_pass"], meta["resting_poses"]
    with open(path, "w") as f:
        json.dump(meta, f)
    old = load_onboarding(tmp_path / "two")
    assert old.view_pass == [0, 0, 0, 0] and old.linked_passes == 1
    assert old.resting_poses[0]["status"] == "frame"
    assert os.path.exists(os.path.join(tmp_path / "two", ONBOARDING_JSON))
