"""Onboarding from the arm's kinematics: the hand-eye / FK frame chain recovers a known pose,
the views agree with each other in the onboarded frame, bad inputs are refused, and a set
survives a save/load round trip."""

import json
import os

import numpy as np
import pytest

from coordar.errors import InputError
from coordar.geometry.camera import backproject
from coordar.geometry.transforms import invert, rotation_angle, transform_points
from coordar_cli.graspkit_main import main
from graspkit.kinematics import PandaKinematics
from graspkit.onboard import (
    HAND_FRAME, T_HAND_CAM, OnboardConfig, SimWristCamera, WristCamera, camera_pose_from_joints,
    load_onboarding, onboard, save_onboarding, viewpoint_directions,
)
from graspkit.robot import HAND_LINK
from sim_scenes.camera import render
from tests.graspkit.conftest import BoxWorld, body_pose

CAMERA = WristCamera(width=160, height=120)
FAST = OnboardConfig(views=4, candidates=12)


class _Scene:
    """The conftest world seen through sim_scenes' renderer (what SimWristCamera needs)."""

    def __init__(self, world: BoxWorld) -> None:
        self.world = world

    def render(self, T_world_cam, K, width, height):
        return render(self.world.client, T_world_cam, K, width, height)


class _LoggingCamera(SimWristCamera):
    """Records the simulator's own camera pose at every capture (for the test's truth)."""

    def __init__(self, *args, **kwargs) -> None:
        super().__init__(*args, **kwargs)
        self.true_poses = []

    def capture(self):
        self.true_poses.append(self.robot.link_pose(HAND_LINK) @ self.T_hand_cam)
        return super().capture()


@pytest.fixture(scope="module")
def onboarded():
    """A box resting at a known pose, onboarded with 4 views; the world's truth alongside."""
    world = BoxWorld(xy=(0.02, -0.03), yaw=0.4)
    try:
        sensor = _LoggingCamera(_Scene(world), world.robot, world.box, CAMERA)
        search = invert(world.robot.T_world_base) @ np.array([0.0, 0.0, 0.0, 1.0])
        result = onboard(world.robot, sensor, search[:3], [world.table, world.box],
                         config=FAST, camera=CAMERA)
        T_world_box = body_pose(world.client, world.box)
        yield result, T_world_box, sensor.true_poses[1:]   # the first capture is the survey
    finally:
        world.close()


def test_convention_hand_eye_camera_looks_along_the_approach_axis():
    assert np.allclose(T_HAND_CAM[:3, :3] @ T_HAND_CAM[:3, :3].T, np.eye(3))
    assert np.isclose(np.linalg.det(T_HAND_CAM[:3, :3]), 1.0)
    assert np.allclose(T_HAND_CAM[:3, 2], [0.0, 0.0, 1.0])        # camera z = hand z
    kin = PandaKinematics()
    T_hand_grip = invert(kin.forward(kin.home_q, HAND_FRAME)) @ kin.forward(kin.home_q)
    assert np.allclose(T_hand_grip[:3, 2], T_HAND_CAM[:3, 2])      # the approach axis


def test_convention_fingers_out_of_the_wrist_camera_view(box_world):
    T_world_cam = box_world.robot.link_pose(HAND_LINK) @ T_HAND_CAM
    out = render(box_world.client, T_world_cam, WristCamera().K, 320, 240)
    assert not (out.seg == box_world.robot.body).any()
    assert (out.seg == box_world.table).any()


def test_fk_camera_pose_matches_the_simulated_camera(box_world):
    kin = PandaKinematics()
    T_fk = box_world.robot.T_world_base @ camera_pose_from_joints(kin, box_world.robot.arm_q())
    T_sim = box_world.robot.link_pose(HAND_LINK) @ T_HAND_CAM
    assert np.abs(T_fk - T_sim).max() < 1e-6


def test_onboarded_poses_recover_the_true_pose(onboarded):
    result, T_world_box, true_cams = onboarded
    assert len(result.views) == FAST.views and result.joint_q.shape == (FAST.views, 7)
    assert np.allclose(result.T_base_obj[:3, :3], np.eye(3))        # base axes
    # The frame's origin is the first view's visible-surface centroid: on the box's near half.
    T_box_obj = invert(T_world_box) @ result.T_world_obj
    assert np.all(np.abs(T_box_obj[:3, 3]) <= np.array([0.025, 0.02, 0.03]) + 1e-3)
    # Every view's T_cam_obj, mapped onto the box by the truth, is the rendered truth.
    for view, T_world_cam in zip(result.views, true_cams):
        T_cam_box_true = invert(T_world_cam) @ T_world_box
        T_cam_box = view.T_cam_obj @ invert(T_box_obj)
        assert np.linalg.norm(T_cam_box[:3, 3] - T_cam_box_true[:3, 3]) < 1e-3
        assert np.rad2deg(rotation_angle(T_cam_box, T_cam_box_true)) < 0.5
        assert np.abs(view.T_world_cam - T_world_cam).max() < 1e-4


def test_views_agree_with_each_other_in_the_object_frame(onboarded):
    """Each view's points, moved into view 0's camera through the object frame, lie on view
    0's depth where both see the surface and never in front of it (a wrong frame would put
    points where view 0 sees empty space or further back)."""
    result, _, _ = onboarded
    first = result.views[0]
    H, W = first.shape
    # Compare where view 0's surface is well defined: inside the mask (not on its rim) and
    # seen nearly face-on (a grazing face changes depth by several mm from pixel to pixel).
    gy, gx = np.gradient(first.depth.astype(np.float64))
    core = first.mask.copy()
    for axis in (0, 1):
        for shift in (-1, 1):
            core &= np.roll(first.mask, shift, axis=axis)
    usable = core & (np.maximum(np.abs(gx), np.abs(gy)) < 0.002)
    residuals = []
    for view in result.views[1:]:
        points = transform_points(first.T_cam_obj @ invert(view.T_cam_obj),   # view -> first
                                  backproject(view.depth, view.K, view.mask)[0])
        uv = np.round(points[:, :2] / points[:, 2:] * np.diag(first.K)[:2]
                      + first.K[:2, 2]).astype(int)
        inside = (uv[:, 0] >= 0) & (uv[:, 0] < W) & (uv[:, 1] >= 0) & (uv[:, 1] < H)
        uv, z = uv[inside], points[inside, 2]
        seen = usable[uv[:, 1], uv[:, 0]]
        dz = z[seen] - first.depth[uv[seen, 1], uv[seen, 0]]
        assert np.mean(dz < -0.003) < 0.02                  # nothing in front of the surface
        residuals.append(dz[np.abs(dz) < 0.01])
    both = np.concatenate(residuals)
    assert len(both) > 50
    assert np.median(np.abs(both)) < 1e-3


def test_viewpoints_spread_in_farthest_point_order():
    d = viewpoint_directions(16, (20.0, 70.0), first_azimuth=np.pi)
    assert np.allclose(np.linalg.norm(d, axis=1), 1.0)
    assert d[0] @ np.array([-1.0, 0.0, 0.0]) > 0.8                 # nearest the given azimuth
    assert d[1] @ d[0] < 0.0                                        # then the far side
    assert len({tuple(np.round(x, 6)) for x in d}) == 16


@pytest.mark.parametrize("kwargs", [dict(views=0), dict(views=4, candidates=3),
                                    dict(elevation_deg=(10.0, 95.0)), dict(fill=0.0)])
def test_bad_config_refused(kwargs):
    with pytest.raises(InputError):
        OnboardConfig(**kwargs)


def test_unreachable_viewpoints_refused_with_a_clear_error(box_world):
    sensor = SimWristCamera(_Scene(box_world), box_world.robot, box_world.box, CAMERA)
    search = invert(box_world.robot.T_world_base) @ np.array([0.0, 0.0, 0.0, 1.0])
    far = OnboardConfig(views=2, candidates=2, distance_m=(1.5, 1.5))
    with pytest.raises(InputError, match="only 0 of 2 viewpoints"):
        onboard(box_world.robot, sensor, search[:3], [box_world.table, box_world.box],
                config=far, camera=CAMERA)
    with pytest.raises(InputError, match="search_point_base"):
        onboard(box_world.robot, sensor, [3.0, 0.0, 0.0], [box_world.table, box_world.box],
                config=FAST, camera=CAMERA)


def test_save_load_round_trip(onboarded, tmp_path):
    result, _, _ = onboarded
    path = save_onboarding(result, tmp_path / "set")
    with open(path) as f:
        meta = json.load(f)
    assert meta["num_views"] == FAST.views and meta["image_size"] == [160, 120]
    assert np.allclose(meta["T_hand_cam"], T_HAND_CAM)
    back = load_onboarding(tmp_path / "set")
    assert np.allclose(back.joint_q, result.joint_q)
    assert np.allclose(meta["K"], result.views[0].K)
    assert np.allclose(back.T_base_obj, result.T_base_obj)
    assert back.frame == result.frame
    for a, b in zip(back.views, result.views):
        assert np.array_equal(a.depth, b.depth) and np.array_equal(a.mask, b.mask)
        assert np.allclose(a.T_cam_obj, b.T_cam_obj) and np.allclose(a.T_world_cam,
                                                                     b.T_world_cam)
    with pytest.raises(InputError):
        load_onboarding(tmp_path)


def test_cli_onboard_writes_a_reference_set(tmp_path):
    from tests.graspkit.test_trials import write_box_obj

    folder = tmp_path / "objects"
    folder.mkdir()
    write_box_obj(str(folder / "box.obj"), (0.045, 0.035, 0.05))
    out = tmp_path / "refs"
    assert main(["onboard", "--objects", str(folder), "--object", "box.obj", "--views", "3",
                 "--out", str(out)]) == 0
    assert sorted(os.listdir(out)) == ["onboarding.json", "view_000.npz", "view_001.npz",
                                       "view_002.npz"]
    assert len(load_onboarding(out).views) == 3
    assert main(["onboard", "--objects", str(folder), "--object", "nope", "--out",
                 str(out)]) == 2


@pytest.mark.slow
def test_trials_with_onboarded_references_pick_a_box(tmp_path):
    """The trial pipeline works in the onboarded frame: the gt pose handed to it is the truth
    mapped into that frame, so its error is zero and the box is picked and placed."""
    from dataclasses import replace

    from graspkit.trials import ONBOARD, run_trials
    from sim_scenes.objects import library
    from tests.graspkit.test_trials import FAST as FAST_TRIALS, write_box_obj

    write_box_obj(str(tmp_path / "box.obj"), (0.045, 0.035, 0.05))
    objects = library(str(tmp_path)).objects
    config = replace(FAST_TRIALS, references=ONBOARD, refs=4, snapshots=0)
    rows, records = run_trials(objects, 1, ["gt"], seed=3, config=config,
                               distractor_pool=objects)
    assert rows[0]["success_rate"] == 100.0, [r.detail or r.failure for r in records]
    assert records[0].rot_err_deg < 1e-3 and records[0].trans_err_mm < 1e-3
    with pytest.raises(InputError, match="config.references"):
        run_trials(objects, 1, ["gt"], config=replace(config, references="nope"))
