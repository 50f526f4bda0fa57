"""Onboarding's viewpoint planning and upright images: the next viewpoint is chosen against
the views actually taken (a refused direction is replaced by a reachable neighbour, no hole is
left), images are turned exactly about the optical axis so that the world's up is at the top,
and the survey finds a small, off-centre object by re-centring and coming closer."""

import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.camera import backproject
from coordar.geometry.transforms import invert, look_at, make_transform, transform_points
from coordar.types import RGBDView
from graspkit.onboard import (
    OnboardConfig, Onboarding, SimWristCamera, WristCamera, candidate_directions,
    load_onboarding, onboard, plan_viewpoints, save_onboarding, turn_image, turn_intrinsics,
    turn_transform, upright_turns, viewpoint_directions,
)
from tests.graspkit.conftest import BoxWorld, body_pose
from tests.graspkit.test_onboard import _Scene

BAND = (20.0, 70.0)
TOWARD_ROBOT = np.array([-1.0, 0.0, 0.0])


def _angles_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(N, M) angles between unit directions a (N, 3) and b (M, 3)."""
    return np.degrees(np.arccos(np.clip(a @ b.T, -1.0, 1.0)))


def _cover_and_separation(d: np.ndarray, reachable: np.ndarray, taken: list[int]):
    """(largest angle from a reachable candidate to its nearest taken view, smallest angle
    between two taken views), degrees."""
    cover = _angles_deg(d[reachable], d[taken]).min(axis=1).max()
    sep = _angles_deg(d[taken], d[taken]) + np.diag(np.full(len(taken), np.inf))
    return cover, sep.min()


# ------------------------------------------------------------------------------ planning
def test_all_reachable_is_farthest_point_order_from_the_robot_side():
    d = candidate_directions(24, BAND)
    calls = []
    taken = plan_viewpoints(d, 24, TOWARD_ROBOT, lambda i: calls.append(i) or True)
    assert taken == calls and sorted(taken) == list(range(24))
    assert taken[0] == int(np.argmax(d @ TOWARD_ROBOT))
    for k in range(1, 24):            # each pick is the farthest of the rest from those before
        nearest = _angles_deg(d, d[taken[:k]]).min(axis=1)
        assert nearest[taken[k]] == pytest.approx(np.delete(nearest, taken[:k]).max())
    np.testing.assert_allclose(viewpoint_directions(24, BAND, np.pi), d[taken])


def test_a_blocked_far_side_view_is_replaced_by_a_reachable_neighbour():
    """The second pick (the far side, lowest) cannot be reached: the greedy plan takes the
    candidate next to it; the plan fixed beforehand (skip and go on) leaves a hole there."""
    d = candidate_directions(48, BAND)
    order = plan_viewpoints(d, 48, TOWARD_ROBOT, lambda i: True)
    far = order[1]
    assert d[far][0] > 0.9                                          # the far side, low
    reachable = np.ones(len(d), dtype=bool)
    reachable[far] = False
    visited = []
    taken = plan_viewpoints(d, 8, TOWARD_ROBOT, lambda i: visited.append(i) or reachable[i])
    assert visited[:2] == order[:2] and far not in taken and len(taken) == 8
    assert _angles_deg(d[taken[1]][None], d[far][None])[0, 0] < 20.0
    fixed = [i for i in order if reachable[i]][:8]
    assert _angles_deg(d[fixed], d[far][None]).min() > 35.0


@pytest.mark.parametrize("blocked_deg", [1.0, 25.0, 40.0])
def test_convention_no_reachable_candidate_farther_than_the_views_are_apart(blocked_deg):
    """Farthest-point coverage of what can be reached: every reachable candidate lies within
    the smallest spacing of the views taken, however big the unreachable cap on the far side,
    and closer to a view than with the order fixed beforehand."""
    d = candidate_directions(48, BAND)
    far_side = np.array([np.cos(np.deg2rad(20.0)), 0.0, np.sin(np.deg2rad(20.0))])
    reachable = _angles_deg(d, far_side[None])[:, 0] >= blocked_deg
    taken = plan_viewpoints(d, 8, TOWARD_ROBOT, lambda i: bool(reachable[i]))
    cover, separation = _cover_and_separation(d, reachable, taken)
    assert cover <= separation + 1e-9
    fixed = [i for i in plan_viewpoints(d, 48, TOWARD_ROBOT, lambda i: True) if reachable[i]][:8]
    assert cover < _cover_and_separation(d, reachable, fixed)[0]


def test_nothing_reachable_tries_every_direction_once():
    d = candidate_directions(12, BAND)
    calls = []
    assert plan_viewpoints(d, 4, TOWARD_ROBOT, lambda i: calls.append(i) and False) == []
    assert sorted(calls) == list(range(12))


@pytest.mark.parametrize("kwargs", [
    dict(directions=np.zeros((0, 3))), dict(directions=np.ones((4, 2))),
    dict(directions=2 * candidate_directions(4, BAND)), dict(count=0),
    dict(first_direction=np.zeros(3)), dict(first_direction=[1.0, np.nan, 0.0]),
])
def test_bad_planning_inputs_refused(kwargs):
    args = dict(directions=candidate_directions(4, BAND), count=2, first_direction=TOWARD_ROBOT,
                visit=lambda i: True) | kwargs
    with pytest.raises(InputError):
        plan_viewpoints(**args)


@pytest.mark.parametrize("kwargs", [dict(distance_scales=()), dict(distance_scales=(1.0, 0.0)),
                                    dict(survey_tries=0), dict(survey_approach=0.0),
                                    dict(survey_approach=1.5)])
def test_bad_new_config_refused(kwargs):
    with pytest.raises(InputError):
        OnboardConfig(**kwargs)


# ---------------------------------------------------------------------------- upright turns
@pytest.mark.parametrize("turns", [0, 1, 2, 3])
def test_turned_image_is_the_turned_camera(turns):
    """Points back-projected from the turned images (turned K) are the original camera's
    points seen from the turned camera, pixel for pixel; turning back restores everything.
    The principal point is off-centre so that every term of the intrinsics is exercised."""
    H, W = 6, 9
    K = np.array([[50.0, 0.0, 3.7], [0.0, 40.0, 2.2], [0.0, 0.0, 1.0]])
    rng = np.random.default_rng(turns)
    rgb = rng.integers(0, 255, (H, W, 3), dtype=np.uint8)
    depth = rng.uniform(0.3, 0.6, (H, W)).astype(np.float32)
    mask = rng.random((H, W)) > 0.3
    rgb2, depth2, mask2, K2 = turn_image(rgb, depth, mask, K, turns)
    assert depth2.shape == ((W, H) if turns % 2 else (H, W)) and mask2.sum() == mask.sum()
    T = turn_transform(turns)
    full = np.ones_like(mask)
    ones2 = np.ones(depth2.shape, dtype=bool)
    points = backproject(depth, K, full)[0]                         # (H*W, 3) original camera
    expected = transform_points(invert(T), points)                  # in the turned camera
    uv = expected[:, :2] / expected[:, 2:] * np.diag(K2)[:2] + K2[:2, 2]
    px = np.rint(uv).astype(int)
    np.testing.assert_allclose(uv, px, atol=1e-9)                   # lands on pixel centres
    np.testing.assert_allclose(depth2[px[:, 1], px[:, 0]], depth.reshape(-1), rtol=1e-6)
    assert np.array_equal(rgb2[px[:, 1], px[:, 0]], rgb.reshape(-1, 3))
    assert np.array_equal(mask2[px[:, 1], px[:, 0]], mask.reshape(-1))
    assert len(backproject(depth2, K2, ones2)[0]) == H * W
    back = turn_image(rgb2, depth2, mask2, K2, -turns)
    for a, b in zip(back, (rgb, depth, mask, K)):
        np.testing.assert_array_equal(a, b)
    np.testing.assert_allclose(turn_intrinsics(K, (H, W), turns), K2)


def test_convention_a_quarter_turn_is_counter_clockwise_in_the_image():
    """One turn: the camera's old x axis (image right) is the turned camera's -y (image up),
    so what was at the right edge is at the top, as ``np.rot90`` shows it."""
    T = turn_transform(1)
    np.testing.assert_allclose(invert(T)[:3, :3] @ [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], atol=1e-12)
    img = np.zeros((2, 3), dtype=np.float32)
    img[0, 2] = 1.0                                                 # top-right pixel
    _, turned, _, _ = turn_image(np.zeros((2, 3, 3), np.uint8), img, img > 0,
                                 np.array([[1.0, 0, 1.0], [0, 1.0, 0.5], [0, 0, 1]]), 1)
    assert turned[0, 0] == 1.0                                      # now top-left
    np.testing.assert_allclose(turn_transform(4), np.eye(4))
    np.testing.assert_allclose(turn_transform(2)[:3, :3], np.diag([-1.0, -1.0, 1.0]),
                               atol=1e-12)


@pytest.mark.parametrize("roll_deg, expected", [(0.0, 0), (180.0, 2), (90.0, 3), (-90.0, 1),
                                                (170.0, 2), (60.0, 3)])
def test_upright_turns_undo_the_roll(roll_deg, expected):
    T = look_at(np.array([0.3, 0.2, 0.25]), np.zeros(3))           # upright, looking down-ish
    a = np.deg2rad(roll_deg)
    T[:3, :3] = T[:3, :3] @ np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0],
                                      [0, 0, 1.0]])
    k = upright_turns(T)
    assert k == expected
    down = (T @ turn_transform(k))[:3, 1]                           # turned image's down axis
    assert down[2] < 0 and down[2] <= min((T @ turn_transform(j))[2, 1] for j in range(4))
    with pytest.raises(InputError):
        upright_turns(T, up=(0.0, 0.0, 0.0))


def test_turns_survive_save_and_load_and_json_keeps_the_camera(tmp_path):
    """A set with a portrait (turned) first view: the JSON still gives the wrist camera's K
    and size, every view keeps its own K, and the turns come back."""
    K = WristCamera(width=16, height=12, fov_y_deg=50.0).K
    depth = np.full((12, 16), 0.4, np.float32)
    mask = np.zeros((12, 16), bool)
    mask[3:8, 4:10] = True
    views, turns = [], (1, 2)
    for k in turns:
        rgb2, depth2, mask2, K2 = turn_image(np.zeros((12, 16, 3), np.uint8), depth, mask, K, k)
        views.append(RGBDView(rgb2, depth2, mask2, K2, T_cam_obj=np.eye(4),
                              T_world_cam=make_transform(np.eye(3), [0, 0, 1.0])))
    onboarding = Onboarding(views, np.zeros((2, 7)), np.eye(4), np.eye(4), np.eye(4),
                            {"origin": "test"}, {}, turns)
    import json
    with open(save_onboarding(onboarding, tmp_path)) as f:
        meta = json.load(f)
    assert meta["image_size"] == [16, 12] and meta["turns"] == [1, 2]
    np.testing.assert_allclose(meta["K"], K)
    back = load_onboarding(tmp_path)
    assert back.turns == turns and back.views[0].shape == (16, 12)
    np.testing.assert_allclose(back.views[0].K, views[0].K)
    with pytest.raises(InputError, match="turns"):
        Onboarding(views, np.zeros((2, 7)), np.eye(4), np.eye(4), np.eye(4), turns=(0,))


# ------------------------------------------------------------------------- in the box world
CAMERA = WristCamera(width=160, height=120)


def _onboard_box(world: BoxWorld, search_xy, config: OnboardConfig):
    sensor = SimWristCamera(_Scene(world), world.robot, world.box, CAMERA)
    search = invert(world.robot.T_world_base) @ np.array([*search_xy, 0.0, 1.0])
    return onboard(world.robot, sensor, search[:3], [world.table, world.box], config=config,
                   camera=CAMERA)


def test_survey_recentres_on_a_small_off_centre_object_and_comes_closer():
    """A 2 cm cube 10 cm off the search point in x and y: from 45 cm it covers fewer pixels
    than needed; the next survey views are centred on it and closer, and find it where it
    is."""
    world = BoxWorld(half_extents=(0.01, 0.01, 0.01), xy=(0.0, 0.0), yaw=0.2)
    try:
        config = OnboardConfig(views=2, candidates=8, min_mask_px=100)
        with pytest.raises(InputError, match="survey views see"):
            _onboard_box(world, (0.1, 0.1), OnboardConfig(views=2, candidates=8,
                                                          min_mask_px=100, survey_tries=1))
        result = _onboard_box(world, (0.1, 0.1), config)
        assert len(result.views) == 2
        T_base_box = invert(world.robot.T_world_base) @ body_pose(world.client, world.box)
        centre = np.array(result.frame["survey_center_base"])
        assert np.linalg.norm(centre[:2] - T_base_box[:2, 3]) < 0.01
        assert 0.01 < result.frame["estimated_diameter_m"] < 0.06
    finally:
        world.close()


def test_onboarded_views_are_upright_and_cover_the_far_side():
    """Eight views of a box 0.5 m in front of the robot: every image has the world's up at its
    top, and some view looks from within 30 degrees of azimuth of the far side (the robot's
    arm cannot reach its lowest viewpoint there)."""
    world = BoxWorld(xy=(0.0, 0.0), yaw=0.4)
    try:
        result = _onboard_box(world, (0.0, 0.0), OnboardConfig(views=8))
        assert len(result.views) == 8
        assert result.skipped.get("ik", 0) >= 1                    # the far side, lowest
        centre = result.T_world_obj[:3, 3]
        azimuths = []
        for view in result.views:
            R = view.T_world_cam[:3, :3]
            assert R[2, 1] < -0.3                                   # image down = world down
            assert R[2, 1] <= min((view.T_world_cam @ turn_transform(k))[2, 1]
                                  for k in range(4)) + 1e-9
            offset = view.T_world_cam[:3, 3] - centre
            azimuths.append(np.degrees(np.arctan2(offset[1], offset[0])))
        assert min(abs(a) for a in azimuths) < 30.0
    finally:
        world.close()
