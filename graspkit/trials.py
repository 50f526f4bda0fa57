"""Pick-and-place trials: a cluttered table, a camera view of the target, a pose source, the
grasp pipeline, the Panda's execution, and the success checks.

Two tasks (:mod:`graspkit.tasks`): ``pick`` puts the object down over a spot in any
orientation; ``reorient`` puts it down at a target pose (the spot and a yaw drawn per trial,
the same face up), placed from the estimated pose, and judges the final true pose against the
target (1.5 cm, 15 degrees), so a wrong orientation estimate fails the trial.

One trial (:func:`run_trial`), for a given object, seed and pose source:

1. a :class:`sim_scenes.scene.TabletopScene` is built with the target among distractors (the
   table surface is z = 0; distractors the target leans on are removed, so it rests on the
   table alone); the Panda stands on the table 0.5 m behind the target; a target spot is chosen
   on free table within reach (no distractor within the hand's span of it) and marked;
2. the robot's camera renders a full-frame RGB-D view with the target mask (depth noise on),
   moving to another viewpoint (up to ``camera_tries``) when the target is hidden;
3. :class:`graspkit.pipeline.GraspPipeline` (built once per object from its reference views)
   estimates the pose with the pose source and picks a reachable, collision-free grasp. With
   ``look_again`` on, an estimate the pipeline's :class:`coordar.types.LookAgainPolicy`
   refuses is not grasped: the camera moves to another viewpoint (drawn as in step 2) and the
   pose is estimated again, up to ``PipelineConfig.max_looks`` looks, after which the robot
   gives up (``gave_up``: a refused grasp, counted apart from the failures). With
   ``pipeline.fuse_looks`` as well, the looks are combined instead of judged each alone
   (:meth:`graspkit.pipeline.GraspPipeline.fuse_looks`): a second viewpoint is taken while the
   estimate is a close call (``PipelineConfig.fuse_policy``) and the candidates of every look
   are scored in every view. Off, the first estimate is acted on whatever its scores. The
   references come from sim_scenes' registration station (``references="station"``, sessions
   with different resting poses, in the mesh frame) or from onboarding with the arm's wrist
   camera in a scene of the object's own (``references="onboard"``,
   :func:`graspkit.onboard.onboard_in_sim`, in the onboarded frame). With onboarded
   references the simulator's truth maps the onboarded frame onto the mesh for evaluation
   only: the pose-error columns, the ``gt`` source's pose and the reorient target are
   expressed in the references' frame; the grasp uses the estimate alone;
4. :class:`graspkit.execution.Executor` runs it and judges pick and place; for ``reorient``
   the place pose is :func:`graspkit.tasks.place_pose` and the final object pose is judged by
   :func:`graspkit.tasks.reorient_success` (a miss is ``missed_target``).

The scene of trial ``i`` depends only on ``(seed, i)`` (the reorient target's yaw on
``(seed, i, 1)``), so every pose source and both tasks see the same scenes and a run is
reproducible. Extra looks draw their cameras from the trial's generator after the first
look, so the first look is the same for every source. Any failure is a counted reason (the
pipeline's declines, the executor's failures, ``target_not_visible``, or ``error`` for an
unexpected exception, whose message is kept in the trial record); a trial never stops the run.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
import pybullet as p

from coordar.errors import InputError
from coordar.geometry.camera import intrinsics_from_fov
from coordar.geometry.transforms import (
    invert, look_at, make_transform, rotation_angle, translation_distance,
)
from coordar.types import LookAgainPolicy, RGBDView
from graspkit.collision import PyBulletCollisionChecker
from graspkit.execution import MISSED_TARGET, ExecutionConfig, Executor
from graspkit.kinematics import PandaKinematics
from graspkit.onboard import OnboardConfig, onboard_in_sim
from graspkit.pipeline import GraspPipeline, PipelineConfig
from graspkit.pose_sources import GROUND_TRUTH, make_pose_source
from graspkit.robot import PandaRobot, PhysicsConfig, configure_physics
from graspkit.tasks import (
    PICK, REORIENT, ReorientConfig, check_task, object_center, object_symmetries, place_pose,
    reorient_error, reorient_success, target_pose,
)

TARGET_NOT_VISIBLE = "target_not_visible"
ERROR = "error"
#: Where the reference views come from (``TrialConfig.references``).
STATION = "station"
ONBOARD = "onboard"
REFERENCE_SOURCES = (STATION, ONBOARD)


@dataclass(frozen=True)
class TrialConfig:
    """Settings of a trial run (metres, radians unless named otherwise).

    Attributes:
        refs: reference views per object.
        references: ``station`` (sim_scenes' registration station, which knows the object's
            pose) or ``onboard`` (the arm's wrist camera, frames from its kinematics).
        ref_size_px: (width, height) of the reference images (station).
        ref_sessions: registration-station sessions (resting poses) the views are split over.
        onboard: onboarding settings (its ``views`` is replaced by ``refs``).
        camera_size_px: (width, height) of the robot camera.
        camera_fov_deg: its vertical field of view.
        camera_distance_m: (min, max) camera distance from the target.
        camera_elevation_deg: (min, max) camera elevation above the table.
        camera_azimuth_deg: (min, max) azimuth about the target, 0 = facing the robot from the
            far side (the arm stays out of the view).
        depth_noise: apply the sensor noise model to the robot camera's depth.
        min_visible_px: fewer visible target pixels than this from every one of
            ``camera_tries`` camera poses means ``target_not_visible``.
        camera_tries: camera poses drawn until the target is visible enough.
        distractors: (min, max) distractor count.
        robot_distance_m: horizontal distance from the robot base to the target.
        spot_radius_m: (min, max) distance of the target spot from the target.
        spot_clearance_m: the spot keeps this distance from every object's footprint.
        place_free_radius_m: distractors closer than this (plus their radius) to the spot are
            removed, so the hand can be lowered there in any orientation.
        snapshots: how many trials (the first ones) keep snapshot images.
        task: ``pick`` or ``reorient`` (see :mod:`graspkit.tasks`).
        reorient: the reorient task's target range and tolerances.
        look_again: refuse estimates the pipeline's ``look_again`` policy does not accept and
            look again from other viewpoints (up to ``pipeline.max_looks``), or, with
            ``pipeline.fuse_looks``, look again while the combined estimate is a close call
            (``pipeline.fuse_policy``); off (the default), one look and its estimate is acted
            on whatever its scores.
        pipeline: grasp selection, the look-again policy and whether the looks are combined.
    """

    refs: int = 8
    references: str = STATION
    ref_size_px: tuple[int, int] = (320, 240)
    ref_sessions: int = 4
    onboard: OnboardConfig = OnboardConfig()
    camera_size_px: tuple[int, int] = (320, 240)
    camera_fov_deg: float = 50.0
    camera_distance_m: tuple[float, float] = (0.45, 0.65)
    camera_elevation_deg: tuple[float, float] = (35.0, 65.0)
    camera_azimuth_deg: tuple[float, float] = (-70.0, 70.0)
    depth_noise: bool = True
    min_visible_px: int = 32
    camera_tries: int = 5
    distractors: tuple[int, int] = (2, 5)
    robot_distance_m: float = 0.5
    spot_radius_m: tuple[float, float] = (0.18, 0.30)
    spot_clearance_m: float = 0.05
    place_free_radius_m: float = 0.12
    snapshots: int = 3
    task: str = PICK
    reorient: ReorientConfig = ReorientConfig()
    look_again: bool = False
    pipeline: PipelineConfig = PipelineConfig()
    execution: ExecutionConfig = ExecutionConfig()
    physics: PhysicsConfig = PhysicsConfig()


@dataclass
class TrialRecord:
    """The outcome of one trial (JSON-friendly).

    ``rot_err_deg`` and ``trans_err_mm`` are the pose estimate's errors; for ``reorient``,
    ``final_pos_err_cm`` and ``final_rot_err_deg`` are those of the object's final true pose to
    the target (see :func:`graspkit.tasks.reorient_error`), recorded whenever the object was
    put down, and ``target_yaw_deg`` is the drawn turn. ``looks`` is the number of viewpoints
    the robot looked from (0 when the target was never seen), ``look_scores`` the confidence x
    margin of each look's estimate; ``gave_up`` marks a trial where the robot refused to grasp
    for want of a trustworthy pose (``failure`` says why: ``low_confidence`` or ``no_pose``),
    which is not a failed grasp. The estimate's fields are those of the look acted on (or,
    when it gave up, of its best look); with the looks combined, of the combined estimate.
    """

    trial: int
    object_name: str
    pose_source: str
    task: str = PICK
    success: bool = False
    picked: bool = False
    placed: bool = False
    failure: str | None = None
    detail: str = ""
    rot_err_deg: float | None = None
    trans_err_mm: float | None = None
    confidence: float | None = None
    margin: float | None = None
    looks: int = 0
    look_scores: list = field(default_factory=list)
    gave_up: bool = False
    grasp_width_m: float | None = None
    lift_m: float | None = None
    place_error_m: float | None = None
    target_yaw_deg: float | None = None
    final_pos_err_cm: float | None = None
    final_rot_err_deg: float | None = None
    wall_s: float = 0.0
    snapshot: dict = field(default_factory=dict, repr=False)


# ------------------------------------------------------------------------------ references
def render_references(record, k: int, size_px: tuple[int, int], seed: int,
                      sessions: int = 4) -> list[RGBDView]:
    """``k`` reference views of ``record`` from sim_scenes' registration station (object alone
    on a plain surface, cameras over the upper hemisphere), ``size_px`` = (W, H).

    The views are split over ``sessions`` station sessions with different resting poses (as
    when an object is turned over and registered again), so the fused cloud also covers the
    side it rested on in the first session. Every view carries its own ``T_cam_obj``.
    """
    from sim_scenes.station import capture_references

    width, height = size_px
    return capture_references(record, k=k, seed=seed, width=width, height=height,
                              resting_poses=max(1, sessions))


# ----------------------------------------------------------------------------------- scene
@dataclass
class TrialWorld:
    """One built trial world: the scene, the robot and the target spot."""

    scene: object
    robot: PandaRobot
    place_xy: np.ndarray
    T_world_cam: np.ndarray
    K: np.ndarray
    spot_body: int


def build_world(record, pool: Sequence, rng: np.random.Generator, config: TrialConfig) -> TrialWorld:
    """Lay out a trial: scene with distractors, the Panda, the target spot and the camera."""
    from sim_scenes.scene import SceneConfig, TabletopScene

    scene = TabletopScene(SceneConfig(distractors=config.distractors))
    scene.build(record, rng, distractor_pool=list(pool))
    configure_physics(scene.client, config.physics)
    # A target leaning on a distractor is not at a pose it keeps alone: it tips over when put
    # down elsewhere (or when its neighbour is bumped). Remove what it leans on and let it
    # settle on the table.
    for _ in range(3):
        touched = {c[2] for c in p.getContactPoints(bodyA=scene.target.body_id,
                                                    physicsClientId=scene.client)}
        leaned_on = [b for b in scene.distractors if b.body_id in touched]
        if not leaned_on:
            break
        for body in leaned_on:
            p.removeBody(body.body_id, physicsClientId=scene.client)
            scene.distractors.remove(body)
        scene.settle()
    T_world_target = scene.object_pose(scene.target)
    target_xy = T_world_target[:2, 3]
    base_xy = target_xy - np.array([config.robot_distance_m, 0.0])
    # Distractors under the robot's base would be knocked about: remove them.
    for body in list(scene.distractors):
        xy = np.array(p.getBasePositionAndOrientation(body.body_id,
                                                      physicsClientId=scene.client)[0][:2])
        if np.linalg.norm(xy - base_xy) < 0.15 + body.record.diameter_m / 2:
            p.removeBody(body.body_id, physicsClientId=scene.client)
            scene.distractors.remove(body)
    robot = PandaRobot(scene.client, make_transform(np.eye(3), [base_xy[0], base_xy[1], 0.0]))
    # Target spot: free table, in reach, beside the target.
    footprints = [(target_xy, record.diameter_m / 2)] + [
        (np.array(p.getBasePositionAndOrientation(b.body_id, physicsClientId=scene.client)[0][:2]),
         b.record.diameter_m / 2) for b in scene.distractors]
    spot = None
    for _ in range(50):
        radius = rng.uniform(*config.spot_radius_m)
        angle = rng.uniform(np.deg2rad(40), np.deg2rad(140)) * rng.choice([-1.0, 1.0])
        xy = target_xy + radius * np.array([np.cos(angle) * 0.5, np.sin(angle)])
        reach = np.linalg.norm(xy - base_xy)
        if not 0.35 <= reach <= 0.7:
            continue
        if all(np.linalg.norm(xy - c) > r + config.spot_clearance_m for c, r in footprints):
            spot = xy
            break
    if spot is None:
        spot = target_xy + np.array([0.0, 0.25 if rng.random() < 0.5 else -0.25])
    # The open hand spans about 10 cm on each side of the gripper: a distractor that close to
    # the spot would stop the lowering early and the object would be dropped from above.
    for body in list(scene.distractors):
        xy = np.array(p.getBasePositionAndOrientation(body.body_id,
                                                      physicsClientId=scene.client)[0][:2])
        if np.linalg.norm(xy - spot) < config.place_free_radius_m + body.record.diameter_m / 2:
            p.removeBody(body.body_id, physicsClientId=scene.client)
            scene.distractors.remove(body)
    vis = p.createVisualShape(p.GEOM_CYLINDER, radius=0.03, length=0.001,
                              rgbaColor=[0.9, 0.1, 0.1, 1.0], physicsClientId=scene.client)
    spot_body = p.createMultiBody(0, -1, vis, basePosition=[spot[0], spot[1], 0.0005],
                                  physicsClientId=scene.client)
    width, height = config.camera_size_px
    K = intrinsics_from_fov(width, height, config.camera_fov_deg)  # exact for the renderer
    return TrialWorld(scene, robot, spot, np.eye(4), K, spot_body)


def sample_camera(world: TrialWorld, config: TrialConfig, rng: np.random.Generator) -> np.ndarray:
    """A camera pose ``T_world_cam`` looking at the target from the far side of the table."""
    centre = world.scene.target_center()
    distance = rng.uniform(*config.camera_distance_m)
    elevation = np.deg2rad(rng.uniform(*config.camera_elevation_deg))
    azimuth = np.deg2rad(rng.uniform(*config.camera_azimuth_deg))
    eye = centre + distance * np.array([np.cos(elevation) * np.cos(azimuth),
                                        np.cos(elevation) * np.sin(azimuth), np.sin(elevation)])
    return look_at(eye, centre)


def capture_query(world: TrialWorld, config: TrialConfig,
                  rng: np.random.Generator) -> RGBDView | None:
    """The robot camera's full-frame view of the target (with ground-truth ``T_cam_obj``).

    Like a robot moving its camera when the target is hidden, up to ``camera_tries`` poses
    are drawn until at least ``min_visible_px`` target pixels are seen; None when none is.
    Sets ``world.T_world_cam``.
    """
    width, height = config.camera_size_px
    view = None
    for _ in range(config.camera_tries):
        world.T_world_cam = sample_camera(world, config, rng)
        out = world.scene.render(world.T_world_cam, world.K, width, height)
        if int((out.seg == world.scene.target.body_id).sum()) >= config.min_visible_px:
            view = world.scene.view(world.T_world_cam, world.K, width, height)
            break
    if view is None:
        return None
    if config.depth_noise:
        from sim_scenes.noise import apply as noisy
        depth = noisy(view.depth, rng)
        mask = view.mask & (depth > 0)
        if int(mask.sum()) < config.min_visible_px:
            return None
        view = RGBDView(view.rgb, depth, mask, view.K, view.T_cam_obj, view.T_world_cam)
    return view


# ----------------------------------------------------------------------------------- trials
class ObjectPlanner:
    """Per-object cache: reference views and a :class:`GraspPipeline` per pose source."""

    def __init__(self, config: TrialConfig, estimators: dict[str, object],
                 kinematics: PandaKinematics, seed: int) -> None:
        self.config = config
        self.estimators = estimators
        self.kin = kinematics
        self.seed = seed
        # object name -> (references, pipeline whose build the others share, per source,
        # T_mesh_ref: the references' frame in the mesh frame, for evaluation only)
        self._cache: dict[str, tuple[list[RGBDView], list[GraspPipeline],
                                     dict[str, GraspPipeline], np.ndarray]] = {}

    def with_config(self, config: TrialConfig) -> "ObjectPlanner":
        """A planner with other trial settings (e.g. another task) sharing this one's cache;
        ``config`` must keep the reference and pipeline settings."""
        if (config.refs, config.references, config.ref_size_px, config.ref_sessions,
                config.onboard, config.pipeline) != (
                self.config.refs, self.config.references, self.config.ref_size_px,
                self.config.ref_sessions, self.config.onboard, self.config.pipeline):
            raise InputError("config: references and pipeline settings must match to share")
        other = ObjectPlanner(config, self.estimators, self.kin, self.seed)
        other._cache = self._cache
        return other

    def _references(self, record) -> tuple[list[RGBDView], np.ndarray]:
        """The reference views of ``record`` and their frame in the mesh frame (4x4)."""
        seed = self.seed * 100_003 + record.object_id
        if self.config.references == ONBOARD:
            onboarding, T_mesh_ref = onboard_in_sim(
                record, seed=seed, config=replace(self.config.onboard, views=self.config.refs),
                robot_distance_m=self.config.robot_distance_m, kinematics=self.kin)
            return onboarding.views, T_mesh_ref
        refs = render_references(record, self.config.refs, self.config.ref_size_px, seed=seed,
                                 sessions=self.config.ref_sessions)
        return refs, np.eye(4)

    def references(self, record) -> tuple[list[RGBDView], np.ndarray]:
        """``record``'s reference views (taken on first use, then cached) and ``T_mesh_ref``
        (:meth:`reference_frame`, evaluation only). Raises what taking them raises (an
        onboarding that cannot reach enough viewpoints: InputError)."""
        refs, _, _, T_mesh_ref = self._entry(record)
        return refs, T_mesh_ref

    def reference_frame(self, record) -> np.ndarray:
        """``T_mesh_ref`` (4x4): the frame of ``record``'s references in its mesh frame, from
        the simulator's truth (identity for the station). For evaluation only: it maps the
        simulator's poses into the frame the pipeline works in."""
        return self._entry(record)[3]

    def _entry(self, record):
        """The cache entry of ``record``, made (references taken) when missing."""
        if record.name not in self._cache:
            refs, T_mesh_ref = self._references(record)
            self._cache.clear()  # one object at a time: keeps memory flat
            self._cache[record.name] = (refs, [], {}, T_mesh_ref)
        return self._cache[record.name]

    def pipeline(self, record, source: str, estimator: object | None = None) -> GraspPipeline:
        """The pipeline of ``record`` with the estimator of ``source``, or with ``estimator``
        (a one-off stand-in, not cached) when given. Every pipeline of an object shares one
        set of references, fused cloud and grasp candidates."""
        refs, built, pipelines, _ = self._entry(record)
        if estimator is None and source in pipelines:
            return pipelines[source]
        chosen = self.estimators[source] if estimator is None else estimator
        if not built:
            built.append(GraspPipeline(refs, chosen, self.kin, config=self.config.pipeline))
        pipeline = built[0].with_estimator(chosen)
        if estimator is None:
            pipelines[source] = pipeline
        return pipeline


def run_trial(trial: int, record, pool: Sequence, source: str, planner: ObjectPlanner,
              seed: int, keep_snapshot: bool = False,
              estimator: object | None = None) -> TrialRecord:
    """One trial of ``planner.config.task``; see the module docstring. Never raises.

    Args:
        estimator: optional stand-in for the estimator of ``source`` (e.g. the ground truth
            with an injected error, :mod:`graspkit.sensitivity`); the query it gets carries
            the true pose only when ``source`` is the ground truth.
    """
    cfg = planner.config
    check_task(cfg.task, "config.task")
    out = TrialRecord(trial=trial, object_name=record.name, pose_source=source, task=cfg.task)
    t0 = time.perf_counter()
    world = None
    try:
        rng = np.random.default_rng([seed, trial])
        world = build_world(record, pool, rng, cfg)
        T_world_obj_start = world.scene.object_pose(world.scene.target)
        query = capture_query(world, cfg, rng)
        if query is None:
            out.failure = TARGET_NOT_VISIBLE
            out.detail = f"fewer than {cfg.min_visible_px} px from {cfg.camera_tries} cameras"
            return out
        pipeline = planner.pipeline(record, source, estimator)
        # The true pose in the references' frame (evaluation, and the gt source, only).
        T_mesh_ref = planner.reference_frame(record)
        views = {0: query}

        def look(i: int) -> RGBDView | None:
            view = views[0] if i == 0 else capture_query(world, cfg, rng)  # moves the camera
            if view is None:
                return None
            views[i] = view
            # only the ground-truth source may see the pose
            return replace(view, T_cam_obj=view.T_cam_obj @ T_mesh_ref
                           if source == GROUND_TRUTH else None)

        obstacles = [world.scene.table_id] + [b.body_id for b in world.scene.distractors]
        checker = PyBulletCollisionChecker(world.robot, obstacles)
        plan = pipeline.plan_looks(
            look, q_current=world.robot.arm_q(),
            max_looks=cfg.pipeline.max_looks if cfg.look_again else 1,
            policy=None if cfg.look_again else LookAgainPolicy.accept_all(),
            fuse=cfg.look_again and cfg.pipeline.fuse_looks,
            T_world_base=world.robot.T_world_base, collision_checker=checker,
            support_height_m=0.0)
        out.looks, out.look_scores = plan.looks, [float(x) for x in plan.look_scores]
        if plan.pose is not None and plan.T_world_cam is not None:
            T_cam_obj_gt = invert(plan.T_world_cam) @ T_world_obj_start @ T_mesh_ref
            out.confidence = float(plan.pose.confidence)
            out.margin = float(plan.pose.margin)
            out.rot_err_deg = float(np.rad2deg(rotation_angle(plan.pose.T_cam_obj, T_cam_obj_gt)))
            out.trans_err_mm = 1000 * translation_distance(plan.pose.T_cam_obj, T_cam_obj_gt)
        if keep_snapshot:
            # the view the plan came from (the best look when the robot gave up)
            shown = next((v for v in views.values() if plan.T_world_cam is not None
                          and np.allclose(v.T_world_cam, plan.T_world_cam)), query)
            out.snapshot["query"] = shown.rgb.copy()
            out.snapshot["mask"] = shown.mask.copy()
        if not plan.ok:
            out.failure, out.detail = plan.decline_reason, plan.detail
            out.gave_up = plan.refused
            return out
        out.grasp_width_m = float(plan.opening_m)
        T_world_grip_place = T_world_obj_target = None
        if cfg.task == REORIENT:
            center_obj = object_center(record)
            yaw = np.random.default_rng([seed, trial, 1]).uniform(*cfg.reorient.yaw_deg)
            out.target_yaw_deg = float(yaw)
            T_world_obj_target = target_pose(T_world_obj_start, center_obj, world.place_xy,
                                             np.deg2rad(yaw))
            # The grasp-in-object transform as estimated: a wrong estimate turns the object.
            # The target (a task given in the mesh frame) is put in the references' frame.
            T_world_grip_place = place_pose(T_world_obj_target @ T_mesh_ref, plan.T_world_obj,
                                            plan.T_world_grip)
        executor = Executor(world.robot, planner.kin, cfg.execution, cfg.physics.timestep_s)
        result = executor.execute(plan.T_world_grip, plan.opening_m, world.scene.target.body_id,
                                  world.place_xy, object_center_world=plan.object_center_world,
                                  q_pregrasp=plan.q_pregrasp, preshape_m=plan.preshape_m,
                                  T_world_grip_place=T_world_grip_place)
        out.picked, out.placed, out.success = result.picked, result.placed, result.success
        out.failure = result.failure
        out.lift_m = float(result.lift_m)
        out.place_error_m = None if np.isnan(result.place_error_m) else float(result.place_error_m)
        if T_world_obj_target is not None and "lowered" in result.stages:
            error = reorient_error(world.scene.object_pose(world.scene.target),
                                   T_world_obj_target, center_obj,
                                   object_symmetries(record, cfg.reorient.symmetry_tol))
            out.final_pos_err_cm = error.position_cm
            out.final_rot_err_deg = error.rotation_deg
            if result.failure in (None, MISSED_TARGET):
                out.success = out.placed = reorient_success(error, cfg.reorient)
                out.failure = None if out.success else MISSED_TARGET
                if not out.success:
                    out.detail = (f"final pose {error.position_cm:.1f} cm and "
                                  f"{error.rotation_deg:.1f} deg from the target")
        if keep_snapshot:
            width, height = cfg.camera_size_px
            T_world_cam = world.T_world_cam if plan.T_world_cam is None else plan.T_world_cam
            out.snapshot["after"] = world.scene.render(T_world_cam, world.K, width,
                                                       height).rgb.copy()
    except Exception as exc:  # a trial never stops the run: count it and keep the message
        out.failure, out.detail = ERROR, f"{type(exc).__name__}: {exc}"
        out.success = out.picked = out.placed = False
    finally:
        out.wall_s = time.perf_counter() - t0
        if world is not None:
            world.scene.close()
    return out


def _stat(values: list, fn) -> float | None:
    return float(fn(values)) if values else None


def failure_counts(records: Sequence[TrialRecord], gave_up: bool = False) -> dict[str, int]:
    """Failure reason -> number of the ``records`` that failed for it (successes left out);
    the trials where the robot gave up are counted apart: only they with ``gave_up``, never
    without."""
    reasons: dict[str, int] = {}
    for r in records:
        if r.failure is not None and bool(r.gave_up) == gave_up:
            reasons[r.failure] = reasons.get(r.failure, 0) + 1
    return reasons


def summarize(records: Sequence[TrialRecord], source: str) -> dict:
    """One results row for a pose source (rates in percent; ``place_rate`` is among the
    picked trials; estimate errors are means over trials that produced a pose; final-pose
    errors (``reorient``) are means and medians over trials where the object was put down).

    ``success_rate + gave_up_rate + failure_rate`` = 100: a trial either succeeds, is given up
    (the robot refused to grasp, ``gave_up_reasons``) or fails (``failure_reasons``);
    ``mean_looks`` is the mean number of viewpoints looked from."""
    rows = [r for r in records if r.pose_source == source]
    n = len(rows)
    picked = sum(r.picked for r in rows)
    reasons = failure_counts(rows)
    gave_up = sum(bool(r.gave_up) for r in rows)
    successes = sum(r.success for r in rows)
    rot = [r.rot_err_deg for r in rows if r.rot_err_deg is not None]
    trans = [r.trans_err_mm for r in rows if r.trans_err_mm is not None]
    final_pos = [r.final_pos_err_cm for r in rows if r.final_pos_err_cm is not None]
    final_rot = [r.final_rot_err_deg for r in rows if r.final_rot_err_deg is not None]
    tasks = sorted({r.task for r in rows})
    return {
        "pose_source": source,
        "task": tasks[0] if len(tasks) == 1 else ",".join(tasks),
        "trials": n,
        "success_rate": 100.0 * successes / max(n, 1),
        "gave_up_rate": 100.0 * gave_up / max(n, 1),
        "failure_rate": 100.0 * (n - successes - gave_up) / max(n, 1),
        "mean_looks": float(np.mean([r.looks for r in rows])) if rows else None,
        "pick_rate": 100.0 * picked / max(n, 1),
        "place_rate": 100.0 * sum(r.placed for r in rows) / max(picked, 1),
        "failure_reasons": dict(sorted(reasons.items())),
        "gave_up_reasons": dict(sorted(failure_counts(rows, gave_up=True).items())),
        "mean_rot_err_deg": float(np.mean(rot)) if rot else None,
        "mean_trans_err_mm": float(np.mean(trans)) if trans else None,
        "mean_final_pos_err_cm": _stat(final_pos, np.mean),
        "median_final_pos_err_cm": _stat(final_pos, np.median),
        "mean_final_rot_err_deg": _stat(final_rot, np.mean),
        "median_final_rot_err_deg": _stat(final_rot, np.median),
        "s_per_trial": float(np.mean([r.wall_s for r in rows])) if rows else None,
    }


def run_trials(objects: Sequence, n_trials: int, pose_sources: Sequence[str], seed: int = 0,
               config: TrialConfig = TrialConfig(), distractor_pool: Sequence | None = None,
               estimators: dict[str, object] | None = None,
               progress: Callable[[TrialRecord], None] | None = None,
               done: Sequence[TrialRecord] = (),
               ) -> tuple[list[dict], list[TrialRecord]]:
    """Run ``n_trials`` trials per pose source on the same scenes.

    Args:
        objects: object records (:class:`sim_scenes.objects.ObjectRecord`); trial ``i`` uses
            object ``perm[i % len(objects)]`` of a seeded permutation.
        n_trials: trials per pose source.
        pose_sources: names (see :mod:`graspkit.pose_sources`).
        seed: the run's seed; scenes depend only on ``(seed, trial)``.
        config: trial settings.
        distractor_pool: records to draw distractors from (default ``objects``).
        estimators: optional ready estimators by source name (else built by name).
        progress: called with each finished :class:`TrialRecord`.
        done: records of trials already run with these settings (a resumed run): those
            ``(trial, pose_source)`` are not run again, and their records take their places.
            Scenes depend on ``(seed, trial)`` alone, so the rest run as they would have.

    Returns:
        (rows, records): one summary row per source (see :func:`summarize`) and every trial.
    """
    if n_trials <= 0:
        raise InputError(f"n_trials: must be positive, got {n_trials}")
    check_task(config.task, "config.task")
    if config.references not in REFERENCE_SOURCES:
        raise InputError(f"config.references: expected one of {', '.join(REFERENCE_SOURCES)}, "
                         f"got {config.references!r}")
    if not objects:
        raise InputError("objects: the object list is empty")
    if not pose_sources:
        raise InputError("pose_sources: give at least one pose source")
    estimators = dict(estimators or {})
    for name in pose_sources:
        if name not in estimators:
            estimators[name] = make_pose_source(name)
    pool = list(distractor_pool) if distractor_pool is not None else list(objects)
    kin = PandaKinematics()
    planner = ObjectPlanner(config, estimators, kin, seed)
    order = np.random.default_rng(seed).permutation(len(objects))
    finished = {(r.trial, r.pose_source): r for r in done}
    records: list[TrialRecord] = []
    for i in range(n_trials):
        record = objects[int(order[i % len(objects)])]
        for source in pose_sources:
            if (i, source) in finished:
                records.append(finished[(i, source)])
                continue
            rec = run_trial(i, record, pool, source, planner, seed,
                            keep_snapshot=i < config.snapshots)
            records.append(rec)
            if progress is not None:
                progress(rec)
    rows = [summarize(records, s) for s in pose_sources]
    return rows, records
