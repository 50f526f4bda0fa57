"""Reference onboarding from the robot's own kinematics: a wrist camera moved by the arm.

The object rests on the table at a pose nobody knows. The arm moves its wrist camera through
K reachable, collision-free viewpoints around it and records an RGB-D view with the object's
mask at each. Every view's camera pose comes from forward kinematics (Pinocchio) of the
measured joint angles composed with the hand-eye transform :data:`T_HAND_CAM`; the object frame
is fixed by the first view; so each reference's ``T_cam_obj`` is known without any object pose
from outside::

    T_base_cam = FK(q_measured, "panda_hand") @ T_hand_cam
    T_base_obj = translation to the centroid of view 0's masked points (base-frame axes)
    T_cam_obj  = inv(T_base_cam) @ T_base_obj

The object frame's axes are those of the robot base (z up, against gravity), its origin the
centroid of the first view's back-projected masked points. It is not the mesh frame (there is
no mesh): every consumer of the references (the estimator, grasp synthesis from the fused
reference cloud) works in this frame.

Viewpoints: ``candidates`` directions over a band of the upper hemisphere around the object's
observed centre (found from a survey view straight down on the search point; a small or
off-centre object is re-centred and looked at from closer, a few times), each at the distance
where the object fills ``fill`` of the image height or, when that is out of reach, at the other
``distance_scales`` of it. The first view is the one nearest the robot; each next one is the
untried candidate farthest from the views actually taken (:func:`plan_viewpoints`), so a
viewpoint the arm cannot reach is replaced by its nearest reachable neighbour instead of
leaving a hole in the coverage. A viewpoint is skipped when no camera roll of ``rolls_deg`` at
any of its distances has an IK solution, when the arm would touch an obstacle (the table, the
object itself), or when too little of the object is seen.

The sensor is anything with ``capture() -> (rgb, depth, mask)`` for the wrist camera where it
physically is (:class:`SimWristCamera` renders PyBullet from the hand link's simulated state
and takes the mask from the simulator's segmentation, as a user's segmenter would give it).

Two resting poses (``OnboardConfig.resting_poses = 2``): one pass shows the object's top and
sides, never the face it rests on. After the first pass the arm grasps the object (its pose is
the identity in the onboarded frame, so the ordinary grasp planner works on the first pass's
references), turns it onto another face, puts it down where it was and backs off, and a second
pass of views is planned and taken the same way around where the object now is
(:mod:`graspkit.resting_pose`). The grasp links the two placements of the object frame::

    T_base_obj2 = FK(q_released, "panda_hand") @ inv(FK(q_closed, "panda_hand")) @ T_base_obj

and, since the object slips a little in the fingers and may tip as it settles, the link is
refined by registering the second pass's fused points onto the first pass's and checked
(enough overlap, no first-pass surface in front of what the second pass saw); the second
pass's views are then posed in the first pass's object frame,
``T_cam_obj = inv(T_base_cam) @ T_base_obj2``. The set keeps K views: the first pass's first
``K - K // 2`` and the second pass's ``K // 2``. When the object cannot be turned (no grasp
that the arm can turn and put down on a face it stands on), slips, or the link fails its
check, the set is the first pass's K views and the reason is recorded.

A set is saved as a folder: ``view_000.npz ...`` (:meth:`coordar.types.RGBDView.save`) and
``onboarding.json`` (the frame definition, hand-eye transform, joint angles per view, the
number of views, intrinsics ``K`` and image size, the pass each view is from, ``view_pass``,
and per pass how it was linked, ``resting_poses``); :func:`load_onboarding` reads it back (a
set without ``view_pass`` is of one resting pose).
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass, field, replace
from typing import Callable, Protocol, Sequence

import numpy as np
import pybullet as p

from coordar.errors import InputError
from coordar.geometry.camera import backproject, intrinsics_from_fov
from coordar.geometry.transforms import invert, look_at, make_transform, transform_points
from coordar.types import RGBDView
from coordar.validation import check_transform
from graspkit.collision import PyBulletCollisionChecker
from graspkit.kinematics import IKConfig, PandaKinematics
from graspkit.resting_pose import TurnOverConfig, link_frames, refine_link, turn_over
from graspkit.robot import HAND_LINK, MAX_OPENING_M, PandaRobot

#: Frame the wrist camera is mounted on (Pinocchio name; PyBullet link :data:`HAND_LINK`).
HAND_FRAME = "panda_hand"

#: The hand-eye transform: the wrist camera (OpenCV axes) in the ``panda_hand`` frame, metres.
#: The camera looks along the hand's approach axis (camera z = hand z); it sits 6 cm off the
#: fingers' plane along hand x and 4 cm forward of the flange, so the fingers and the palm stay
#: below the bottom edge of the image (camera y = -hand x, x = hand y).
T_HAND_CAM = make_transform(np.array([[0.0, -1.0, 0.0],
                                      [1.0, 0.0, 0.0],
                                      [0.0, 0.0, 1.0]]), [0.06, 0.0, 0.04])

FRAME_ORIGIN = "centroid of the first view's back-projected masked points"
FRAME_AXES = "robot base (panda_link0) axes, z up"
ONBOARDING_JSON = "onboarding.json"


@dataclass(frozen=True)
class WristCamera:
    """The wrist-mounted RGB-D camera.

    Attributes:
        width, height: image size in pixels.
        fov_y_deg: vertical field of view (square pixels, principal point at the centre).
    """

    width: int = 320
    height: int = 240
    fov_y_deg: float = 50.0

    @property
    def K(self) -> np.ndarray:
        """3x3 intrinsics in pixels."""
        return intrinsics_from_fov(self.width, self.height, self.fov_y_deg)


@dataclass(frozen=True)
class OnboardConfig:
    """Viewpoint planning settings (metres, degrees where named).

    Attributes:
        views: K, the reference views to record.
        elevation_deg: (min, max) elevation of the viewpoints above the horizontal plane
            through the object's observed centre.
        candidates: viewpoint directions spread over that band, tried greedily against the
            views taken (more give IK more chances and fill a hole closer to where it was).
        fill: the object's estimated diameter over the image height at the viewing distance.
        distance_m: (min, max) camera distance from the observed centre.
        distance_scales: the viewing distance times these, tried in order at a direction
            until one is reachable (clipped to ``distance_m``).
        rolls_deg: camera rolls about the optical axis tried, in order, at each distance until
            IK succeeds.
        survey_height_m: height of the survey camera above the search point (looking down).
        survey_tries: survey views at most; after one that sees the object with fewer than
            ``min_mask_px`` pixels, the next is centred on what it saw and
            ``survey_approach`` times as high (no lower than ``distance_m[0]``).
        survey_approach: height factor from one survey view to the next, in (0, 1].
        min_mask_px: a view seeing fewer object pixels than this is skipped.
        settle_steps: physics steps the arm is held at a viewpoint before the joints are read.
        collision_margin_m: the arm keeps this far from the table and the object.
        ik: IK settings of the viewpoints.
        resting_poses: 1, or 2 to turn the object over after the first pass and view it
            again (:mod:`graspkit.resting_pose`); the set still holds ``views`` views, the
            second pass's ``views // 2`` of them (fewer when fewer were reachable) in place of
            the first pass's last ones. A second pass that fails leaves the first pass's set.
        turn: how the object is turned over and the two passes linked.
    """

    views: int = 8
    elevation_deg: tuple[float, float] = (20.0, 70.0)
    candidates: int = 48
    fill: float = 0.45
    distance_m: tuple[float, float] = (0.15, 0.55)
    distance_scales: tuple[float, ...] = (1.0, 0.8, 1.25)
    rolls_deg: tuple[float, ...] = (0.0, 180.0, 90.0, -90.0)
    survey_height_m: float = 0.45
    survey_tries: int = 3
    survey_approach: float = 0.65
    min_mask_px: int = 200
    settle_steps: int = 24
    collision_margin_m: float = 0.005
    ik: IKConfig = IKConfig(restarts=3)
    resting_poses: int = 1
    turn: TurnOverConfig = TurnOverConfig()

    def __post_init__(self) -> None:
        if not isinstance(self.views, (int, np.integer)) or self.views < 1:
            raise InputError(f"views: must be an integer >= 1, got {self.views!r}")
        if self.resting_poses not in (1, 2) or isinstance(self.resting_poses, bool):
            raise InputError(f"resting_poses: must be 1 or 2, got {self.resting_poses!r}")
        if self.resting_poses == 2 and self.views < 2:
            raise InputError(f"views: two resting poses need at least 2 views, got "
                             f"{self.views}")
        if self.candidates < self.views:
            raise InputError(f"candidates: must be >= views ({self.views}), got "
                             f"{self.candidates}")
        lo, hi = self.elevation_deg
        if not 0.0 < lo <= hi < 90.0:
            raise InputError(f"elevation_deg: need 0 < min <= max < 90, got {self.elevation_deg}")
        if not 0.0 < self.fill <= 1.0:
            raise InputError(f"fill: must be in (0, 1], got {self.fill}")
        if not 0.0 < self.distance_m[0] <= self.distance_m[1]:
            raise InputError(f"distance_m: need 0 < min <= max, got {self.distance_m}")
        if not self.distance_scales or min(self.distance_scales) <= 0.0:
            raise InputError(f"distance_scales: give at least one factor > 0, got "
                             f"{self.distance_scales}")
        if not self.rolls_deg:
            raise InputError("rolls_deg: give at least one roll")
        if not isinstance(self.survey_tries, (int, np.integer)) or self.survey_tries < 1:
            raise InputError(f"survey_tries: must be an integer >= 1, got {self.survey_tries!r}")
        if not 0.0 < self.survey_approach <= 1.0:
            raise InputError(f"survey_approach: must be in (0, 1], got {self.survey_approach}")


class WristSensor(Protocol):
    """The wrist camera as a user's driver gives it: an image where the camera is now."""

    def capture(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """(rgb HxWx3 uint8, depth HxW float32 metres, object mask HxW bool)."""


@dataclass
class Onboarding:
    """A reusable reference set recorded by the arm.

    Attributes:
        views: the K reference views, each with ``T_cam_obj`` (onboarded object frame) and
            ``T_world_cam``.
        joint_q: (K, 7) measured arm joint angles of each view (radians).
        T_base_obj: 4x4 onboarded object frame in the robot base (translation only).
        T_world_base: 4x4 robot base in the world at onboarding (metres).
        T_hand_cam: 4x4 hand-eye transform used.
        frame: how the object frame was defined (origin, axes, the view that fixed it).
        skipped: viewpoints given up, by reason (``ik``, ``collision``, ``not_visible``).
        view_pass: (K,) the resting pose (pass) each view was taken in, 0 or 1.
        resting_poses: one record per pass tried: ``pass``, ``status`` (``frame`` for the
            pass that defines the frame, ``linked``, or why a second pass was not used),
            ``T_base_obj`` (the object frame in the base during that pass, for a linked pass),
            ``views`` kept, and how the pass was linked (``link``: the kinematic link, the
            registration's correction and its fit check).
    """

    views: list[RGBDView]
    joint_q: np.ndarray
    T_base_obj: np.ndarray
    T_world_base: np.ndarray
    T_hand_cam: np.ndarray
    frame: dict = field(default_factory=dict)
    skipped: dict[str, int] = field(default_factory=dict)
    view_pass: list[int] = field(default_factory=list)
    resting_poses: list[dict] = field(default_factory=list)

    def __post_init__(self) -> None:
        if not self.view_pass:
            self.view_pass = [0] * len(self.views)
        if len(self.view_pass) != len(self.views):
            raise InputError(f"view_pass: expected {len(self.views)} entries, got "
                             f"{len(self.view_pass)}")
        if not self.resting_poses:
            self.resting_poses = [{"pass": 0, "status": "frame", "views": len(self.views),
                                   "T_base_obj": np.asarray(self.T_base_obj).tolist()}]

    @property
    def T_world_obj(self) -> np.ndarray:
        """4x4 onboarded object frame in the world at the first pass."""
        return self.T_world_base @ self.T_base_obj

    @property
    def linked_passes(self) -> int:
        """Resting poses whose views are in the set (1 or 2)."""
        return len(set(self.view_pass))


# ------------------------------------------------------------------------------ geometry
def camera_pose_from_joints(kinematics: PandaKinematics, q: np.ndarray,
                            T_hand_cam: np.ndarray = T_HAND_CAM) -> np.ndarray:
    """``T_base_cam`` (4x4, metres): FK of the hand at joint angles ``q`` (7,) rad composed
    with the hand-eye transform."""
    return kinematics.forward(q, HAND_FRAME) @ check_transform(T_hand_cam, "T_hand_cam")


def frame_from_view(depth: np.ndarray, mask: np.ndarray, K: np.ndarray,
                    T_base_cam: np.ndarray) -> np.ndarray:
    """The onboarded object frame ``T_base_obj`` (4x4): base-frame axes, origin at the
    centroid of the masked points of ``depth`` (HxW metres) back-projected with ``K`` and
    placed in the base by ``T_base_cam``."""
    points_cam, _ = backproject(depth, K, mask)
    if len(points_cam) == 0:
        raise InputError("mask: no valid depth inside the mask of the first view")
    points_base = transform_points(check_transform(T_base_cam, "T_base_cam"), points_cam)
    return make_transform(np.eye(3), points_base.mean(axis=0))


def candidate_directions(n: int, elevation_deg: tuple[float, float]) -> np.ndarray:
    """(n, 3) unit directions from the object to the camera spread evenly over a band of the
    upper hemisphere (``elevation_deg`` (min, max) in degrees, base-frame axes, z up; the
    registration station's spiral, :func:`sim_scenes.station.hemisphere_viewpoints`)."""
    from sim_scenes.station import hemisphere_viewpoints

    pairs = hemisphere_viewpoints(n, elevation_deg)
    return np.array([[np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)]
                     for az, el in pairs])                                  # (n, 3)


def plan_viewpoints(directions: np.ndarray, count: int, first_direction: np.ndarray,
                    visit: Callable[[int], bool]) -> list[int]:
    """Greedy viewpoint order against the views actually taken.

    While no view is taken, the untried direction nearest ``first_direction`` is tried; after
    that, the untried direction farthest (largest angle to its nearest taken direction) from
    the taken ones. ``visit(i)`` tries direction ``i`` (moves the arm, takes the view) and
    says whether a view was taken; a refused direction does not count as covered, so the next
    pick still sees the hole and fills it with the nearest candidate that can be reached.
    Ties go to the lower index (deterministic).

    Args:
        directions: (N, 3) unit directions (any frame).
        count: views wanted, >= 1; stops early when every direction has been tried.
        first_direction: (3,) where the first view should be (need not be unit length).
        visit: ``visit(i) -> bool``, called once per tried direction, in the order chosen.

    Returns:
        The indices of the taken directions, in the order they were taken (<= count).
    """
    d = np.asarray(directions, dtype=np.float64)
    if d.ndim != 2 or d.shape[1] != 3 or len(d) == 0 or not np.all(np.isfinite(d)):
        raise InputError(f"directions: expected (N, 3) finite values, got shape {d.shape}")
    if not np.allclose(np.linalg.norm(d, axis=1), 1.0, atol=1e-6):
        raise InputError("directions: must be unit vectors")
    start = np.asarray(first_direction, dtype=np.float64).reshape(-1)
    if start.shape != (3,) or not np.all(np.isfinite(start)) or np.linalg.norm(start) == 0:
        raise InputError(f"first_direction: expected 3 finite values, not all 0, got "
                         f"{first_direction}")
    if not isinstance(count, (int, np.integer)) or count < 1:
        raise InputError(f"count: must be an integer >= 1, got {count!r}")
    tried = np.zeros(len(d), dtype=bool)
    nearest_cos = np.full(len(d), -np.inf)         # (N,) cosine to the nearest taken direction
    taken: list[int] = []
    while len(taken) < count and not tried.all():
        score = d @ start if not taken else -nearest_cos          # higher is picked first
        i = int(np.argmax(np.where(tried, -np.inf, score)))
        tried[i] = True
        if visit(i):
            taken.append(i)
            nearest_cos = np.maximum(nearest_cos, d @ d[i])
    return taken


def viewpoint_directions(n: int, elevation_deg: tuple[float, float],
                         first_azimuth: float) -> np.ndarray:
    """(n, 3) unit directions from the object to the camera over an elevation band, in the
    order :func:`plan_viewpoints` tries them when every one can be reached: farthest-point
    order from the one nearest azimuth ``first_azimuth`` (radians, base frame) at the lowest
    elevation."""
    d = candidate_directions(n, elevation_deg)
    start = np.array([np.cos(first_azimuth), np.sin(first_azimuth), 0.0])
    return d[plan_viewpoints(d, n, start, lambda i: True)]


def pose_in_mesh_frame(T_cam_obj: np.ndarray, T_mesh_obj: np.ndarray) -> np.ndarray:
    """A pose in the onboarded frame re-expressed in the object's mesh frame (4x4, metres):
    ``T_cam_mesh = T_cam_obj @ inv(T_mesh_obj)``.

    For evaluation only: ``T_mesh_obj`` (the onboarded frame in the mesh frame) comes from the
    simulator's truth (:func:`onboard_in_sim`); a robot has no mesh frame and works in the
    onboarded frame throughout. Use it on an estimate (or a reference's ``T_cam_obj``) made
    with onboarded references before comparing it with a mesh-frame ground truth.

    Args:
        T_cam_obj: 4x4 pose of the onboarded object frame in some camera.
        T_mesh_obj: 4x4 onboarded object frame in the mesh frame.

    Returns:
        4x4 ``T_cam_mesh``, the mesh frame in the same camera.
    """
    return (check_transform(T_cam_obj, "T_cam_obj")
            @ invert(check_transform(T_mesh_obj, "T_mesh_obj")))


# ----------------------------------------------------------------------------- the robot
class SimWristCamera:
    """The simulated wrist camera: renders a scene from where the hand link is in PyBullet.

    The mask is the simulator's segmentation of ``object_body``, as a segmenter would give it.

    Args:
        scene: a :class:`sim_scenes.scene.TabletopScene` (anything with ``render(T_world_cam,
            K, width, height)`` returning ``rgb``, ``depth``, ``seg``).
        robot: the robot carrying the camera.
        object_body: PyBullet body id of the object.
        camera: the camera model.
        T_hand_cam: where the camera is mounted.
        noise: optional :class:`sim_scenes.noise.DepthNoise`, with ``rng``.
    """

    def __init__(self, scene, robot: PandaRobot, object_body: int,
                 camera: WristCamera = WristCamera(), T_hand_cam: np.ndarray = T_HAND_CAM,
                 noise=None, rng: np.random.Generator | None = None) -> None:
        self.scene, self.robot, self.object_body = scene, robot, int(object_body)
        self.camera, self.T_hand_cam = camera, check_transform(T_hand_cam, "T_hand_cam")
        self.noise, self.rng = noise, rng or np.random.default_rng(0)

    def capture(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        T_world_cam = self.robot.link_pose(HAND_LINK) @ self.T_hand_cam
        out = self.scene.render(T_world_cam, self.camera.K, self.camera.width,
                                self.camera.height)
        depth = out.depth if self.noise is None else self.noise.apply(out.depth, self.rng)
        return out.rgb, depth, (out.seg == self.object_body) & (depth > 0)


def _hold_at(robot: PandaRobot, q: np.ndarray, steps: int) -> np.ndarray:
    """Put the arm at ``q`` (fingers open), hold it there with its motors for ``steps``
    physics steps and return the measured joint angles (7,)."""
    robot.reset(q, MAX_OPENING_M)
    for _ in range(steps):
        p.stepSimulation(physicsClientId=robot.client)
    return robot.arm_q()


def _plan_view(kin: PandaKinematics, checker: PyBulletCollisionChecker, center_base: np.ndarray,
               eyes_base: Sequence[np.ndarray], config: OnboardConfig, T_hand_cam: np.ndarray,
               reasons: dict[str, int]) -> np.ndarray | None:
    """Arm angles (7,) that put the camera at the first reachable of ``eyes_base`` (each (3,),
    in order; at each every roll of ``config.rolls_deg``) looking at ``center_base``,
    collision-free; None (with the reason counted once) when there are none."""
    T_cam_hand = invert(T_hand_cam)
    reached = False
    for eye in eyes_base:
        for roll in np.deg2rad(config.rolls_deg):
            T_base_cam = look_at(eye, center_base)
            c, s = np.cos(roll), np.sin(roll)
            T_base_cam[:3, :3] = T_base_cam[:3, :3] @ np.array([[c, -s, 0], [s, c, 0],
                                                                [0, 0, 1.0]])
            result = kin.inverse(T_base_cam @ T_cam_hand, q_init=kin.home_q, frame=HAND_FRAME,
                                 config=config.ik)
            if not result.success:
                continue
            reached = True
            if not checker.collides(result.q, MAX_OPENING_M):
                return result.q
    key = "collision" if reached else "ik"
    reasons[key] = reasons.get(key, 0) + 1
    return None


def _survey(robot: PandaRobot, sensor: WristSensor, kin: PandaKinematics,
            checker: PyBulletCollisionChecker, search: np.ndarray, config: OnboardConfig,
            camera: WristCamera, T_hand_cam: np.ndarray) -> np.ndarray:
    """(N, 3) base-frame points of the object seen from above ``search``: straight down from
    ``config.survey_height_m``; when too few pixels are seen, re-centred on them and closer,
    up to ``config.survey_tries`` views."""
    target, height, seen = search, config.survey_height_m, 0
    for _ in range(config.survey_tries):
        reasons: dict[str, int] = {}
        q = _plan_view(kin, checker, target, [target + [0.0, 0.0, height]], config,
                       T_hand_cam, reasons)
        if q is None:
            raise InputError(f"search_point_base: no survey pose above {target} "
                             f"({', '.join(reasons)}); is it within the arm's reach?")
        q_meas = _hold_at(robot, q, config.settle_steps)
        _, depth, mask = sensor.capture()
        mask = mask & (depth > 0)
        seen = int(mask.sum())
        if seen == 0:
            break
        points = transform_points(camera_pose_from_joints(kin, q_meas, T_hand_cam),
                                  backproject(depth, camera.K, mask)[0])
        if seen >= config.min_mask_px:
            return points
        # too small or at the edge of the image: centre on it and come closer
        target = np.array([*points[:, :2].mean(axis=0), search[2]])
        height = max(height * config.survey_approach, config.distance_m[0])
    raise InputError(f"search_point_base: the survey views see {seen} object pixels at most "
                     f"(< {config.min_mask_px}) from {config.survey_tries} heights; is the "
                     f"object near {search}?")


@dataclass
class _Pass:
    """The views one pass took: measured joints, ``T_base_cam`` and images of each, and the
    survey's estimate of the object (centre (3,) in the base, diameter, viewing distance)."""

    q: list[np.ndarray]
    frames: list[np.ndarray]
    images: list[tuple[np.ndarray, np.ndarray, np.ndarray]]
    center: np.ndarray
    diameter: float
    distance: float


def _take_pass(robot: PandaRobot, sensor: WristSensor, kin: PandaKinematics,
               checker: PyBulletCollisionChecker, search: np.ndarray, count: int,
               config: OnboardConfig, camera: WristCamera, T_hand_cam: np.ndarray,
               reasons: dict[str, int]) -> _Pass:
    """Survey the object near ``search`` (base frame) and take up to ``count`` views of it:
    the first nearest the robot (the base is at the origin of its own frame), each next one
    farthest from those taken (:func:`plan_viewpoints`); the arm goes home at the end."""
    K = camera.K
    points = _survey(robot, sensor, kin, checker, search, config, camera, T_hand_cam)
    center = points.mean(axis=0)
    diameter = float(np.clip(2.0 * np.linalg.norm(points - center, axis=1).max(), 0.02, 0.5))
    distance = float(np.clip(diameter * K[1, 1] / (config.fill * camera.height),
                             *config.distance_m))
    distances = list(dict.fromkeys(float(np.clip(distance * f, *config.distance_m))
                                   for f in config.distance_scales))
    taken = _Pass([], [], [], center, diameter, distance)
    directions = candidate_directions(config.candidates, config.elevation_deg)

    def visit(i: int) -> bool:
        q = _plan_view(kin, checker, center, [center + r * directions[i] for r in distances],
                       config, T_hand_cam, reasons)
        if q is None:
            return False
        q_meas = _hold_at(robot, q, config.settle_steps)
        rgb, depth, mask = sensor.capture()
        if int((mask & (depth > 0)).sum()) < config.min_mask_px:
            reasons["not_visible"] = reasons.get("not_visible", 0) + 1
            return False
        taken.q.append(q_meas)
        taken.frames.append(camera_pose_from_joints(kin, q_meas, T_hand_cam))  # T_base_cam
        taken.images.append((rgb, depth, mask))
        return True

    plan_viewpoints(directions, count, np.array([-center[0], -center[1], 0.0]), visit)
    robot.reset(kin.home_q)
    return taken


def _posed_views(taken: _Pass, T_base_obj: np.ndarray, K: np.ndarray,
                 T_world_base: np.ndarray) -> list[RGBDView]:
    """The views of a pass posed in the object frame placed at ``T_base_obj``."""
    return [RGBDView(rgb, depth, mask, K, T_cam_obj=invert(T_base_cam) @ T_base_obj,
                     T_world_cam=T_world_base @ T_base_cam)
            for (rgb, depth, mask), T_base_cam in zip(taken.images, taken.frames)]


def onboard(robot: PandaRobot, sensor: WristSensor, search_point_base: np.ndarray,
            obstacles: Sequence[int], kinematics: PandaKinematics | None = None,
            config: OnboardConfig = OnboardConfig(), camera: WristCamera = WristCamera(),
            T_hand_cam: np.ndarray = T_HAND_CAM, object_body: int | None = None,
            timestep_s: float = 1.0 / 240.0) -> Onboarding:
    """Record K reference views of the object near ``search_point_base`` with the wrist camera.

    With ``config.resting_poses`` = 2 the arm then turns the object over
    (:func:`graspkit.resting_pose.turn_over`), views it again and links the second pass's
    views into the first pass's object frame (see the module docstring); when any step of that
    fails the first pass's set is returned, with the reason in ``resting_poses``.

    Args:
        robot: the Panda (its PyBullet world holds the object).
        sensor: the wrist camera's driver (``capture() -> (rgb, depth, mask)``).
        search_point_base: (3,) where the object roughly is, in the robot base (metres; a
            point on the table): the survey camera looks straight down on it.
        obstacles: PyBullet bodies the arm must not touch (the table, the object itself).
        kinematics: the robot model (default :class:`PandaKinematics`).
        config: viewpoint planning settings.
        camera: the wrist camera model (its ``K`` goes into every view).
        T_hand_cam: the hand-eye transform.
        object_body: the object's PyBullet body, needed to turn it over (two resting poses:
            the executor's contact signals).
        timestep_s: the world's simulation step (seconds), for the turn-over's motions.

    Returns:
        :class:`Onboarding`; no object pose from outside is used.

    Raises:
        InputError: bad arguments; the survey views do not see the object; fewer than
            ``config.views`` viewpoints of the first pass were reachable, collision-free and
            saw the object.
    """
    T_hand_cam = check_transform(T_hand_cam, "T_hand_cam")
    search = np.asarray(search_point_base, dtype=np.float64).reshape(-1)
    if search.shape != (3,) or not np.all(np.isfinite(search)):
        raise InputError(f"search_point_base: expected 3 finite values, got {search_point_base}")
    if config.resting_poses == 2 and object_body is None:
        raise InputError("object_body: two resting poses need the object's body to turn it over")
    kin = kinematics or PandaKinematics()
    checker = PyBulletCollisionChecker(robot, obstacles, margin_m=config.collision_margin_m)
    K = camera.K
    reasons: dict[str, int] = {}

    first = _take_pass(robot, sensor, kin, checker, search, config.views, config, camera,
                       T_hand_cam, reasons)
    if len(first.q) < config.views:
        raise InputError(f"config.views: only {len(first.q)} of {config.views} viewpoints "
                         f"were reachable, collision-free and saw the object (skipped: "
                         f"{reasons}); lower the number of views or move the object closer")

    _, depth0, mask0 = first.images[0]
    T_base_obj = frame_from_view(depth0, mask0, K, first.frames[0])
    frame = {"origin": FRAME_ORIGIN, "axes": FRAME_AXES, "defined_by_view": 0,
             "hand_frame": HAND_FRAME, "survey_center_base": first.center.tolist(),
             "estimated_diameter_m": first.diameter, "view_distance_m": first.distance}
    result = Onboarding(_posed_views(first, T_base_obj, K, robot.T_world_base),
                        np.array(first.q), T_base_obj, robot.T_world_base.copy(),
                        T_hand_cam.copy(), frame, reasons)
    if config.resting_poses == 1:
        return result
    return _second_pass(result, robot, sensor, kin, checker, int(object_body), obstacles,
                        config, camera, timestep_s)


def _second_pass(first: Onboarding, robot: PandaRobot, sensor: WristSensor,
                 kin: PandaKinematics, checker: PyBulletCollisionChecker, object_body: int,
                 obstacles: Sequence[int], config: OnboardConfig, camera: WristCamera,
                 timestep_s: float) -> Onboarding:
    """Turn the object over, view it again, link the frames; ``first`` when any step fails."""
    record: dict = {"pass": 1, "views": 0}

    def unchanged(status: str, detail: str) -> Onboarding:
        record.update(status=status, detail=detail)
        robot.reset(kin.home_q)
        return replace(first, resting_poses=[*first.resting_poses, record])

    turn = turn_over(robot, first.views, first.T_base_obj, object_body, obstacles, kin,
                     config.turn, timestep_s)
    record.update(grasps_tried=turn.tries, turn_deg=turn.angle_deg,
                  support_margin_m=turn.support_margin_m)
    if not turn.ok:
        return unchanged(f"not_turned: {turn.reason}", turn.detail)
    T_base_hand_closed = kin.forward(turn.q_closed, HAND_FRAME)
    T_base_hand_released = kin.forward(turn.q_released, HAND_FRAME)
    T_base_obj_kin = link_frames(T_base_hand_closed, T_base_hand_released, first.T_base_obj)
    record["link"] = {"method": "grasp kinematics, refined by registration onto the first pass",
                      "q_closed": turn.q_closed.tolist(), "q_released": turn.q_released.tolist(),
                      "T_base_obj_kinematic": T_base_obj_kin.tolist()}
    robot.reset(kin.home_q)

    # Where the link says the object now is: survey there, then the views as in the first pass.
    from coordar.selection.surface import fused_reference_cloud

    cloud_obj = fused_reference_cloud(first.views)
    cloud_base = transform_points(T_base_obj_kin, cloud_obj)
    search = np.array([*cloud_base[:, :2].mean(axis=0), cloud_base[:, 2].min()])
    reasons: dict[str, int] = {}
    wanted = config.views // 2
    try:
        second = _take_pass(robot, sensor, kin, checker, search, wanted, config, camera,
                            first.T_hand_cam, reasons)
    except InputError as exc:
        return unchanged("not_viewed", str(exc))
    record["skipped"] = reasons
    if not second.q:
        return unchanged("not_viewed", f"no viewpoint of the second pass was usable "
                                       f"(skipped: {reasons})")
    views_kin = _posed_views(second, T_base_obj_kin, camera.K, first.T_world_base)
    diameter = float(np.linalg.norm(np.ptp(cloud_obj, axis=0)))
    fit = refine_link(first.views, views_kin, diameter, config.turn.link)
    record["link"]["fit"] = fit.as_dict()
    if not fit.accepted:
        return unchanged("link_rejected", fit.reason)
    T_kin_obj = invert(fit.T_obj_kin)
    T_base_obj2 = T_base_obj_kin @ T_kin_obj
    keep = config.views - len(second.q)
    views = list(first.views[:keep]) + [replace(v, T_cam_obj=v.T_cam_obj @ T_kin_obj)
                                        for v in views_kin]
    record.update(status="linked", views=len(second.q), T_base_obj=T_base_obj2.tolist())
    passes = [{**first.resting_poses[0], "views": keep}, record]
    skipped = dict(first.skipped)
    for key, n in reasons.items():
        skipped[key] = skipped.get(key, 0) + n
    return replace(first, views=views,
                   joint_q=np.concatenate([first.joint_q[:keep], np.array(second.q)]),
                   skipped=skipped, view_pass=[0] * keep + [1] * len(second.q),
                   resting_poses=passes)


# ----------------------------------------------------------------------------------- I/O
def save_onboarding(onboarding: Onboarding, folder: str | os.PathLike) -> str:
    """Write the set to ``folder``: ``view_000.npz ...`` and ``onboarding.json`` (with the pass
    of each view, ``view_pass``, and how the passes were linked, ``resting_poses``); returns
    the JSON path."""
    if not onboarding.views:
        raise InputError("onboarding: has no views")
    os.makedirs(folder, exist_ok=True)
    names = []
    for i, view in enumerate(onboarding.views):
        names.append(f"view_{i:03d}.npz")
        view.save(os.path.join(folder, names[-1]))
    height, width = onboarding.views[0].shape
    meta = {
        "views": names, "num_views": len(names), "image_size": [width, height],
        "K": onboarding.views[0].K.tolist(),
        "frame": {**onboarding.frame, "T_base_obj": onboarding.T_base_obj.tolist()},
        "T_world_base": onboarding.T_world_base.tolist(),
        "T_hand_cam": onboarding.T_hand_cam.tolist(),
        "joint_q": np.asarray(onboarding.joint_q).tolist(),
        "skipped": onboarding.skipped,
        "view_pass": [int(i) for i in onboarding.view_pass],
        "resting_poses": onboarding.resting_poses,
    }
    path = os.path.join(folder, ONBOARDING_JSON)
    with open(path, "w") as f:
        json.dump(meta, f, indent=1)
    return path


def load_onboarding(folder: str | os.PathLike) -> Onboarding:
    """Read a set written by :func:`save_onboarding` (a set without ``view_pass`` is one of a
    single resting pose)."""
    path = os.path.join(folder, ONBOARDING_JSON)
    if not os.path.exists(path):
        raise InputError(f"folder: no {ONBOARDING_JSON} in {folder}")
    with open(path) as f:
        meta = json.load(f)
    views = [RGBDView.load(os.path.join(folder, name)) for name in meta["views"]]
    if any(v.T_cam_obj is None for v in views):
        raise InputError(f"folder: a view in {folder} has no T_cam_obj")
    frame = dict(meta["frame"])
    T_base_obj = np.array(frame.pop("T_base_obj"))
    # a set of one resting pose may carry neither key: every view is of the first pass
    return Onboarding(views, np.array(meta["joint_q"]), T_base_obj,
                      np.array(meta["T_world_base"]), np.array(meta["T_hand_cam"]), frame,
                      dict(meta.get("skipped", {})), list(meta.get("view_pass", [])),
                      list(meta.get("resting_poses", [])))


# ----------------------------------------------------------------------- in a simulation
def onboard_in_sim(record, seed: int = 0, config: OnboardConfig = OnboardConfig(),
                   camera: WristCamera = WristCamera(), robot_distance_m: float = 0.5,
                   kinematics: PandaKinematics | None = None, truth: dict | None = None,
                   ) -> tuple[Onboarding, np.ndarray]:
    """Onboard ``record`` in a scene of its own: the object dropped at a seeded resting pose
    on a table (surface z = 0, near the origin), the Panda ``robot_distance_m`` behind it.

    The robot is told only where to search (the point on the table in front of it).

    Args:
        truth: when given, filled with evaluation-only facts from the simulator's truth: for a
            second pass that got as far as a kinematic link, ``link``: the errors of the
            kinematic and of the refined link against the object's true motion (rotation in
            degrees, translation of the frame origin in millimetres, and the mean displacement
            of the mesh's points as a fraction of the diameter), and the link's status.

    Returns:
        (onboarding, T_mesh_obj): the set, and for evaluation only the onboarded frame in the
        object's mesh frame (``inv(T_world_mesh) @ T_world_obj`` with the object's true pose
        during the first pass), which maps the onboarded frame onto the mesh for the views of
        every pass (:func:`pose_in_mesh_frame`).
    """
    from graspkit.robot import PhysicsConfig, configure_physics
    from sim_scenes.scene import SceneConfig, TabletopScene

    scene = TabletopScene(SceneConfig(distractors=(0, 0)))
    physics = PhysicsConfig()
    try:
        scene.build(record, np.random.default_rng([seed, 7]))
        configure_physics(scene.client, physics)
        T_world_base = make_transform(np.eye(3), [-robot_distance_m, 0.0, 0.0])
        robot = PandaRobot(scene.client, T_world_base)
        sensor = SimWristCamera(scene, robot, scene.target.body_id, camera)
        # the first pass's views leave the object where it rests (the arm never touches it)
        T_world_mesh = scene.object_pose(scene.target)
        result = onboard(robot, sensor, np.array([robot_distance_m, 0.0, 0.0]),
                         [scene.table_id, scene.target.body_id], kinematics, config, camera,
                         object_body=scene.target.body_id, timestep_s=physics.timestep_s)
        if config.resting_poses == 1:
            T_world_mesh = scene.object_pose(scene.target)
        T_mesh_obj = invert(T_world_mesh) @ result.T_world_obj
        if truth is not None and len(result.resting_poses) > 1:
            truth.clear()
            second = result.resting_poses[1]
            if "link" in second:
                T_base_true = (invert(T_world_base) @ scene.object_pose(scene.target)
                               @ T_mesh_obj)
                truth["link"] = _link_errors(second, T_base_true, T_mesh_obj, record)
        return result, T_mesh_obj
    finally:
        scene.close()


def _link_errors(second: dict, T_base_obj_true: np.ndarray, T_mesh_obj: np.ndarray,
                 record) -> dict:
    """Errors of a second pass's kinematic and refined links against the true placement of
    the object frame (evaluation only)."""
    from coordar.geometry.transforms import rotation_angle, translation_distance
    from sim_scenes.objects import load_model_points

    points_obj = transform_points(invert(T_mesh_obj), load_model_points(record, 1024))
    link = second["link"]
    kinematic = np.array(link["T_base_obj_kinematic"])
    out = {"status": second["status"], "diameter_m": float(record.diameter_m)}
    estimates = {"kinematic": kinematic}
    if "fit" in link:
        estimates["refined"] = kinematic @ invert(np.array(link["fit"]["T_obj_kin"]))
        out.update(overlap=link["fit"]["overlap"], free_space=link["fit"]["free_space"])
    for name, T in estimates.items():
        E = invert(T_base_obj_true) @ T
        shift = np.linalg.norm(transform_points(E, points_obj) - points_obj, axis=1).mean()
        out[f"{name}_rot_deg"] = float(np.degrees(rotation_angle(T, T_base_obj_true)))
        out[f"{name}_trans_mm"] = 1000.0 * translation_distance(T, T_base_obj_true)
        out[f"{name}_add_frac"] = float(shift / record.diameter_m)
    return out
