"""Onboarding's viewpoint planning: the next viewpoint is chosen against the views actually
taken (a refused direction is replaced by a reachable neighbour, no hole is left), and the
survey finds a small, off-centre object by re-centring and coming closer."""

import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.transforms import invert
from graspkit.onboard import (
    OnboardConfig, SimWristCamera, WristCamera, candidate_directions, onboard, plan_viewpoints,
    viewpoint_directions,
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


def test_onboarded_views_cover_the_far_side():
    """Eight views of a box 0.5 m in front of the robot: the arm cannot reach the lowest
    viewpoint on the far side, and a view from within 30 degrees of azimuth of it is taken
    instead (the plan fixed before the arm moved left none nearer than 41 degrees)."""
    world = BoxWorld(xy=(0.0, 0.0), yaw=0.4)
    try:
        result = _onboard_box(world, (0.0, 0.0), OnboardConfig(views=8))
        assert len(result.views) == 8
        assert result.skipped.get("ik", 0) >= 1
        centre = result.T_world_obj[:3, 3]
        azimuths = []
        for view in result.views:
            offset = view.T_world_cam[:3, 3] - centre
            azimuths.append(np.degrees(np.arctan2(offset[1], offset[0])))
        assert min(abs(a) for a in azimuths) < 30.0
    finally:
        world.close()
