"""The robotics component as one small typed API: reference views in, a world-frame grasp out.

Build a :class:`GraspPipeline` once from the reference views of an object (this fuses them and
synthesises the grasp candidates in the object frame); then call :meth:`GraspPipeline.plan` per
camera frame with the query RGB-D, the target mask, the intrinsics and the camera extrinsics.
The pose estimator is anything with ``estimate(query, references) -> PoseEstimate`` (or a plain
callable with that signature), e.g. ``coordar.estimator.PoseEstimator``.

The result, :class:`GraspPlan`, carries the pose estimate, the chosen gripper pose
``T_world_grip`` (frame ``panda_grasptarget``, see :mod:`graspkit.kinematics`), the opening width,
the arm configurations of the pre-grasp and the grasp, or the reason it declines:

- ``no_pose``: the estimator raised a (``ValueError``-derived) estimation error;
- ``low_confidence``: the estimate is not sure enough to act on (``PipelineConfig.look_again``,
  a :class:`coordar.types.LookAgainPolicy` on its confidence and margin);
- ``no_grasp_candidates``: no antipodal grasp fits the gripper (e.g. the object is too wide);
- ``no_reachable_grasp``: every candidate tried is out of reach, collides with the world or
  the table, or approaches more than ``max_tilt_deg`` from straight down.

:meth:`GraspPipeline.plan_looks` is the robot's loop around :meth:`GraspPipeline.plan`: while the
estimate is refused (or the estimator fails), move the camera to another viewpoint and estimate
again, up to ``PipelineConfig.max_looks`` looks; then grasp, or give up with the reason. Each
look is judged alone, or, with ``PipelineConfig.fuse_looks``, the looks are combined
(:meth:`GraspPipeline.fuse_looks`): the best hypotheses of every look so far are scored in
every look's view, so a half-turn one viewpoint cannot tell from the true pose is settled by
the next.

Nothing here needs PyBullet; pass a ``collision_checker`` (e.g.
:class:`graspkit.collision.PyBulletCollisionChecker`) to test the arm against the world.

Example:
    >>> pipeline = GraspPipeline(references, estimator, T_world_base=T_world_base,
    ...                          support_height_m=0.625)
    >>> plan = pipeline.plan_frame(rgb, depth, mask, K, T_world_cam)
    >>> plan.ok, plan.decline_reason
    (True, None)
"""

from __future__ import annotations

import copy
import time
from dataclasses import dataclass, field, replace
from typing import Callable, Protocol, Sequence, Union, runtime_checkable

import numpy as np

from coordar.errors import InputError
from coordar.geometry.roc import estimate_diameter
from coordar.geometry.transforms import invert, transform_points
from coordar.pose.flips import distinct_poses
from coordar.references import ReferenceSet
from coordar.selection.config import SelectionConfig
from coordar.selection.multiview import choose_across_views
from coordar.types import Hypothesis, LookAgainPolicy, PoseEstimate, RGBDView
from coordar.validation import check_transform
from graspkit.collision import PlaneCheck, gripper_min_heights
from graspkit.grasps import (
    FusedCloud, GraspCandidate, GraspConfig, evaluate_grasp, flipped, fuse_reference_points,
    square_up, synthesize_grasps,
)
from graspkit.kinematics import PandaKinematics
from graspkit.robot import MAX_OPENING_M

NO_POSE = "no_pose"
LOW_CONFIDENCE = "low_confidence"
NO_GRASP_CANDIDATES = "no_grasp_candidates"
NO_REACHABLE_GRASP = "no_reachable_grasp"


@runtime_checkable
class PoseEstimatorLike(Protocol):
    """Anything that estimates the query's object pose from reference views."""

    def estimate(self, query: RGBDView, references: Sequence[RGBDView]) -> PoseEstimate: ...


EstimatorArg = Union[PoseEstimatorLike, Callable[[RGBDView, Sequence[RGBDView]], PoseEstimate]]


#: When a combined estimate (``PipelineConfig.fuse_looks``) is sure enough to stop looking and
#: grasp: chosen on development objects (training split), see ``PipelineConfig.fuse_policy``.
FUSE_POLICY = LookAgainPolicy(min_margin=0.1)


class ConfigurationChecker(Protocol):
    """Collision test of an arm configuration: returns a truthy value when it collides."""

    def collides(self, q_arm: np.ndarray, opening_m: float = MAX_OPENING_M) -> object: ...


@dataclass(frozen=True)
class PipelineConfig:
    """Grasp selection settings.

    Attributes:
        look_again: when an estimate is sure enough to grasp on; a refused one is declined
            with ``low_confidence``, and :meth:`GraspPipeline.plan_looks` looks again. None
            (the default): the calibrated policy for the pipeline's number of references,
            :meth:`coordar.types.LookAgainPolicy.calibrated`.
        max_looks: viewpoints :meth:`GraspPipeline.plan_looks` tries, the first included,
            before it gives up.
        fuse_looks: :meth:`GraspPipeline.plan_looks` combines the looks
            (:meth:`GraspPipeline.fuse_looks`) instead of judging each alone: after each extra
            look the estimate is the candidate that best explains every view so far.
        fuse_policy: with ``fuse_looks``, when the estimate (the first look's, then the
            combined one) is sure enough to stop looking and grasp. The default,
            :data:`FUSE_POLICY` (``margin >= 0.1``), asks for another view exactly when two
            different answers explain the views about equally (most wrong estimates are such
            close calls: a half-turn of a near-symmetric object).
        fuse_final: with ``fuse_looks``, after the last look the combined estimate is grasped
            when this accepts it, else the robot gives up (default: accept all; on the
            development objects a margin threshold here refused at least as many right
            combined estimates as wrong ones: a texture-less, near-symmetric object seen from
            anywhere leaves its right and its half-turned pose equally close calls).
        fuse_candidates: with ``fuse_looks``, how many of each look's best distinct hypotheses
            become candidates.
        max_tilt_deg: approaches more than this from straight down are not considered.
        align_max_deg: candidates are turned about their closing axis toward a vertical
            approach by up to this much (the synthesis samples approaches every 30 degrees).
        top_down_weight: weight of approach verticality vs the candidate's own score.
        max_tries: candidates tried with IK (best first, near-duplicates skipped, see
            :func:`diverse`) before declining.
        runtime_seeds: seeds of the per-frame synthesis with gravity as the approach hint
            (0 = only the build-time candidates).
        pregrasp_distance_m: stand-off of the pre-grasp along the approach (must match the
            executor's).
        approach_checks: intermediate poses between pre-grasp and grasp collision-checked.
        closing_checks: finger openings from the object's width up to the pre-shape opening
            checked at the grasp (a distractor between the fingers and the object collides).
        support_clearance_m: the gripper's box model must stay this far above the support
            plane. PyBullet's finger hulls reach about 1 mm past the box model, and the world
            collision check refuses anything within 1 mm of the table, so less than 2 mm here
            plans (backed-off) grasps on flat objects that the world check then refuses.
        max_backoff_m: a grasp that would dip under the plane is moved back along its approach
            by up to this much (a shallower grasp) before it is given up.
        grasp: grasp synthesis settings.
    """

    look_again: LookAgainPolicy | None = None
    max_looks: int = 3
    fuse_looks: bool = False
    fuse_policy: LookAgainPolicy = FUSE_POLICY
    fuse_final: LookAgainPolicy = LookAgainPolicy()
    fuse_candidates: int = 4
    max_tilt_deg: float = 60.0
    align_max_deg: float = 20.0
    level_max_deg: float = 10.0
    top_down_weight: float = 0.4
    max_tries: int = 120
    runtime_seeds: int = 120
    pregrasp_distance_m: float = 0.10
    approach_checks: int = 2
    closing_checks: int = 3
    support_clearance_m: float = 0.0025
    max_backoff_m: float = 0.015
    grasp: GraspConfig = GraspConfig()

    def __post_init__(self) -> None:
        if self.look_again is not None and not isinstance(self.look_again, LookAgainPolicy):
            raise InputError(f"look_again: expected a LookAgainPolicy, got "
                             f"{type(self.look_again).__name__}")
        if not (isinstance(self.max_looks, int) and self.max_looks >= 1):
            raise InputError(f"max_looks: expected an int >= 1, got {self.max_looks!r}")
        for name in ("fuse_policy", "fuse_final"):
            if not isinstance(getattr(self, name), LookAgainPolicy):
                raise InputError(f"{name}: expected a LookAgainPolicy, got "
                                 f"{type(getattr(self, name)).__name__}")
        if not (isinstance(self.fuse_candidates, int) and not isinstance(self.fuse_candidates, bool)
                and self.fuse_candidates >= 1):
            raise InputError(f"fuse_candidates: expected an int >= 1, got "
                             f"{self.fuse_candidates!r}")


#: Declines that refuse to grasp for want of a trustworthy pose: after the last look they are
#: the robot giving up, not a failed grasp.
REFUSALS = (NO_POSE, LOW_CONFIDENCE)


@dataclass
class GraspPlan:
    """The pipeline's answer for one frame.

    Attributes:
        pose: the estimate (None when the estimator failed).
        T_world_obj: 4x4 estimated object pose in the world, or None.
        T_world_grip: 4x4 chosen gripper pose (``panda_grasptarget``) in the world, or None.
        opening_m: object width between the pads at that grasp (metres).
        preshape_m: finger opening for the approach (metres); the gripper approaches this open
            and closes on the object.
        q_pregrasp, q_grasp: (7,) arm joint angles (radians) of the pre-grasp and grasp poses.
        candidate: the object-frame candidate that was chosen.
        decline_reason: None when a grasp was chosen, else one of the module's reasons.
        detail: a human-readable explanation of a decline.
        tried: candidates examined.
        object_center_obj: (3,) the object's centre in its own frame (reference cloud's
            bounding-box centre), used to aim the place.
        timing_ms: wall time per stage.
        T_world_cam: 4x4 camera pose of the view the plan was made from, or None.
        looks: viewpoints looked from (:meth:`GraspPipeline.plan_looks`; 1 for :meth:`plan`).
        look_scores: ``LookAgainPolicy.score`` (confidence x margin) of the estimate after each
            look (with ``fuse_looks``, the combined one from the second look on), NaN for a
            look without one.
    """

    pose: PoseEstimate | None = None
    T_world_obj: np.ndarray | None = None
    T_world_grip: np.ndarray | None = None
    opening_m: float = float("nan")
    preshape_m: float = float("nan")
    q_pregrasp: np.ndarray | None = None
    q_grasp: np.ndarray | None = None
    candidate: GraspCandidate | None = None
    decline_reason: str | None = None
    detail: str = ""
    tried: int = 0
    object_center_obj: np.ndarray | None = None
    timing_ms: dict[str, float] = field(default_factory=dict)
    T_world_cam: np.ndarray | None = None
    looks: int = 1
    look_scores: list[float] = field(default_factory=list)

    @property
    def ok(self) -> bool:
        return self.decline_reason is None

    @property
    def refused(self) -> bool:
        """True when declined for want of a trustworthy pose (:data:`REFUSALS`): the robot
        did not grasp, as opposed to a grasp that could not be planned."""
        return self.decline_reason in REFUSALS

    @property
    def T_grip_obj(self) -> np.ndarray | None:
        """The believed object pose in the gripper at the grasp, or None."""
        if self.T_world_grip is None or self.T_world_obj is None:
            return None
        return invert(self.T_world_grip) @ self.T_world_obj

    @property
    def object_center_world(self) -> np.ndarray | None:
        """(3,) believed centre of the object in the world (the reference cloud's bounding-box
        centre through ``T_world_obj``), or None."""
        if self.T_world_obj is None or self.object_center_obj is None:
            return None
        return self.T_world_obj[:3, :3] @ self.object_center_obj + self.T_world_obj[:3, 3]


def diverse(ranked: list[tuple[float, np.ndarray, GraspCandidate]], n: int,
            min_distance_m: float = 0.006, min_angle_deg: float = 15.0,
            ) -> list[tuple[float, np.ndarray, GraspCandidate]]:
    """The best ``n`` of ``ranked`` (best first) that differ from every better one kept: by
    ``min_distance_m`` in position or ``min_angle_deg`` in the approach or the closing axis
    (the closing axis up to sign). Near-duplicates fail for the same reason, so trying them
    wastes the budget."""
    kept: list[tuple[float, np.ndarray, GraspCandidate]] = []
    cos_min = np.cos(np.deg2rad(min_angle_deg))
    positions = np.zeros((0, 3))
    approaches = np.zeros((0, 3))
    closings = np.zeros((0, 3))
    for item in ranked:
        T = item[1]
        if len(kept):
            close = ((np.linalg.norm(positions - T[:3, 3], axis=1) < min_distance_m)
                     & (approaches @ T[:3, 2] > cos_min)
                     & (np.abs(closings @ T[:3, 1]) > cos_min))
            if close.any():
                continue
        kept.append(item)
        positions = np.vstack([positions, T[:3, 3]])
        approaches = np.vstack([approaches, T[:3, 2]])
        closings = np.vstack([closings, T[:3, 1]])
        if len(kept) == n:
            break
    return kept


@dataclass(frozen=True)
class _World:
    T_world_base: np.ndarray
    T_base_world: np.ndarray
    checker: ConfigurationChecker | None
    plane: PlaneCheck | None
    home_x_world: np.ndarray


class GraspPipeline:
    """Pose-driven grasp planning for one object known by its reference views.

    Args:
        references: reference views of the object with known ``T_cam_obj``.
        estimator: object with ``estimate(query, references)`` or a callable of that shape.
        kinematics: the robot model (default :class:`PandaKinematics`).
        T_world_base: 4x4 robot base pose in the world (metres).
        config: selection settings.
        collision_checker: optional arm-vs-world test (see :class:`ConfigurationChecker`).
        support_height_m: optional world z of the table the object stands on; the gripper is
            kept above it without any simulator.
    """

    def __init__(self, references: Sequence[RGBDView], estimator: EstimatorArg,
                 kinematics: PandaKinematics | None = None,
                 T_world_base: np.ndarray = np.eye(4), config: PipelineConfig = PipelineConfig(),
                 collision_checker: ConfigurationChecker | None = None,
                 support_height_m: float | None = None) -> None:
        if not (isinstance(estimator, PoseEstimatorLike) or callable(estimator)):
            raise InputError("estimator: needs an estimate(query, references) method or must be "
                             "callable as estimator(query, references)")
        self.references = list(references)
        # what the estimator derives from the references alone, kept for every estimate
        self.reference_set = ReferenceSet(self.references)
        t0 = time.perf_counter()
        self.cloud: FusedCloud = fuse_reference_points(
            self.references, config.grasp.voxel_m, config.grasp.normal_neighbours)
        self.candidates: list[GraspCandidate] = synthesize_grasps(self.cloud, config.grasp)
        self.build_ms = 1000 * (time.perf_counter() - t0)
        self.estimator = estimator
        self.kin = kinematics or PandaKinematics()
        self.config = config
        self.T_world_base = check_transform(T_world_base, "T_world_base")
        self.collision_checker = collision_checker
        self.support_height_m = support_height_m
        #: the look-again policy in force: the config's, else the calibrated one
        self.policy = (config.look_again if config.look_again is not None
                       else LookAgainPolicy.calibrated(max(1, len(self.references))))

    def with_estimator(self, estimator: EstimatorArg) -> "GraspPipeline":
        """The same pipeline (references, cloud, candidates, settings shared) with another pose
        estimator; builds nothing."""
        if not (isinstance(estimator, PoseEstimatorLike) or callable(estimator)):
            raise InputError("estimator: needs an estimate(query, references) method or must be "
                             "callable as estimator(query, references)")
        other = copy.copy(self)
        other.estimator = estimator
        return other

    def _world(self, T_world_base, collision_checker, support_height_m) -> "_World":
        """The robot's surroundings for one call: the constructor's unless overridden."""
        T = self.T_world_base if T_world_base is None else check_transform(
            T_world_base, "T_world_base")
        height = self.support_height_m if support_height_m is None else support_height_m
        return _World(
            T_world_base=T, T_base_world=invert(T),
            checker=self.collision_checker if collision_checker is None else collision_checker,
            plane=None if height is None else PlaneCheck(float(height),
                                                         self.config.support_clearance_m),
            # Of a grasp and its half-turn twin, the one whose x axis is nearer the home
            # posture's needs less wrist rotation.
            home_x_world=(T @ self.kin.forward(self.kin.home_q))[:3, 0])

    # ---------------------------------------------------------------------------- estimation
    def _estimate(self, query: RGBDView) -> PoseEstimate:
        if isinstance(self.estimator, PoseEstimatorLike):
            return self.estimator.estimate(query, self.reference_set)
        return self.estimator(query, self.reference_set)

    def plan_frame(self, rgb: np.ndarray, depth: np.ndarray, mask: np.ndarray, K: np.ndarray,
                   T_world_cam: np.ndarray, q_current: np.ndarray | None = None,
                   **world) -> GraspPlan:
        """:meth:`plan` from raw arrays: rgb HxWx3 uint8, depth HxW metres, target mask HxW
        bool, K 3x3, T_world_cam 4x4 (keyword overrides as in :meth:`plan`)."""
        query = RGBDView(rgb=rgb, depth=depth, mask=mask, K=K, T_world_cam=T_world_cam)
        return self.plan(query, q_current, **world)

    def plan(self, query: RGBDView, q_current: np.ndarray | None = None, *,
             T_world_base: np.ndarray | None = None,
             collision_checker: ConfigurationChecker | None = None,
             support_height_m: float | None = None,
             policy: LookAgainPolicy | None = None) -> GraspPlan:
        """Estimate the object pose in ``query`` and choose a grasp.

        Args:
            query: the camera frame with the target mask; ``query.T_world_cam`` is required.
            q_current: (7,) current arm joint angles, the IK seed (default the home posture).
            T_world_base, collision_checker, support_height_m: override the constructor's
                for this call (e.g. a new scene per frame).
            policy: overrides :attr:`policy` for this call (``LookAgainPolicy.accept_all()``
                acts on every estimate).
        """
        policy = self.policy if policy is None else policy
        plan = self._estimated(query)
        if plan.decline_reason is not None:
            return plan
        return self._grasp_if_accepted(plan, policy, q_current, T_world_base=T_world_base,
                                       collision_checker=collision_checker,
                                       support_height_m=support_height_m)

    def _estimated(self, query: RGBDView) -> GraspPlan:
        """A plan holding the estimate of ``query`` (``pose``, ``look_scores``), not yet judged
        or grasped; declined with ``no_pose`` when the estimator fails or its pose is not a
        rigid transform."""
        if query.T_world_cam is None:
            raise InputError("query: T_world_cam (camera extrinsics) is required")
        plan = GraspPlan(object_center_obj=self.cloud.center, T_world_cam=query.T_world_cam)
        t0 = time.perf_counter()
        try:
            estimate = self._estimate(query)
        except ValueError as err:  # the project's estimation errors are ValueErrors
            plan.decline_reason, plan.detail = NO_POSE, f"estimator failed: {err}"
            return plan
        plan.timing_ms["estimate"] = 1000 * (time.perf_counter() - t0)
        if not isinstance(estimate, PoseEstimate):
            raise InputError(f"estimator: returned {type(estimate).__name__}, not PoseEstimate")
        plan.pose = estimate
        plan.look_scores = [LookAgainPolicy.score(estimate)]
        try:
            check_transform(estimate.T_cam_obj, "estimate.T_cam_obj")
        except ValueError as err:
            plan.decline_reason, plan.detail = NO_POSE, str(err)
        return plan

    def _grasp_if_accepted(self, plan: GraspPlan, policy: LookAgainPolicy,
                           q_current: np.ndarray | None, **world) -> GraspPlan:
        """Decline ``plan`` (its ``pose`` set, in the camera ``plan.T_world_cam``) with
        ``low_confidence`` when ``policy`` refuses the estimate, else choose its grasp."""
        why_not = policy.why_not(plan.pose)
        if why_not is not None:
            plan.decline_reason = LOW_CONFIDENCE
            plan.detail = f"not sure enough to grasp ({why_not}): look again"
            return plan
        plan.T_world_obj = plan.T_world_cam @ plan.pose.T_cam_obj
        t1 = time.perf_counter()
        self.select(plan, plan.T_world_obj, q_current, **world)
        plan.timing_ms["select"] = 1000 * (time.perf_counter() - t1)
        return plan

    def plan_looks(self, look: Callable[[int], RGBDView | None],
                   q_current: np.ndarray | None = None, *, max_looks: int | None = None,
                   policy: LookAgainPolicy | None = None, fuse: bool | None = None,
                   **world) -> GraspPlan:
        """Look, estimate, and while the estimate is refused look again from elsewhere.

        ``look(i)`` moves the camera to its ``i``-th viewpoint (``i`` = 0 is the first) and
        returns the view (``T_world_cam`` set), or None when the target cannot be seen from
        there.

        Each look judged alone (``fuse`` off): the first look whose estimate ``policy``
        accepts is planned (:meth:`plan`): it is the best estimate above the threshold, since
        no earlier look reached it. After ``max_looks`` looks without an accepted estimate the
        robot gives up: the plan of the best-scored look, declined with ``low_confidence``.

        Looks combined (``fuse`` on): the first look's estimate, then after each further look
        the combined estimate of all looks so far (:meth:`fuse_looks`, in the latest look's
        camera), is planned as soon as ``config.fuse_policy`` (or ``policy``) accepts it.
        After ``max_looks`` looks the last combined estimate is planned when
        ``config.fuse_final`` accepts it; otherwise the robot gives up with ``low_confidence``.

        Either way a plan that finds no reachable grasp is returned as it is (looking again
        would not move the object), and a give-up is ``no_pose`` when no look gave an
        estimate; its detail lists the score after every look.

        Args:
            look: the viewpoint callback, see above.
            q_current: (7,) current arm joint angles (IK seed).
            max_looks: overrides ``config.max_looks`` (1 = no second look).
            policy: overrides :attr:`policy` (each look alone) or ``config.fuse_policy``.
            fuse: overrides ``config.fuse_looks``.
            world: ``T_world_base``, ``collision_checker``, ``support_height_m`` as in
                :meth:`plan`, the same for every look.

        Returns:
            the :class:`GraspPlan`, with ``looks`` (how many viewpoints were used) and
            ``look_scores`` (confidence x margin after each look, NaN when a look had no
            estimate).
        """
        max_looks = self.config.max_looks if max_looks is None else max_looks
        if not (isinstance(max_looks, int) and max_looks >= 1):
            raise InputError(f"max_looks: expected an int >= 1, got {max_looks!r}")
        if not callable(look):
            raise InputError("look: expected a callable look(i) -> RGBDView | None")
        if self.config.fuse_looks if fuse is None else fuse:
            return self._plan_fused_looks(look, q_current, max_looks,
                                          self.config.fuse_policy if policy is None else policy,
                                          world)
        policy = self.policy if policy is None else policy
        scores: list[float] = []
        best: GraspPlan | None = None
        for i in range(max_looks):
            query = look(i)
            if query is None:
                scores.append(float("nan"))
                continue
            plan = self.plan(query, q_current, policy=policy, **world)
            scores.append(plan.look_scores[0] if plan.look_scores else float("nan"))
            if not plan.refused:
                plan.looks, plan.look_scores = i + 1, scores
                return plan
            if best is None or (plan.pose is not None and (
                    best.pose is None or LookAgainPolicy.score(plan.pose)
                    > LookAgainPolicy.score(best.pose))):
                best = plan
        return self._gave_up(best, max_looks, scores, f"accepted: {policy.describe()}")

    def _gave_up(self, plan: GraspPlan | None, looks: int, scores: list[float],
                 rule: str) -> GraspPlan:
        """``plan`` (or a ``no_pose`` plan when no look was seen) as the robot giving up."""
        if plan is None:
            plan = GraspPlan(object_center_obj=self.cloud.center, decline_reason=NO_POSE,
                             detail="the target was seen from no viewpoint")
        shown = ", ".join("-" if np.isnan(x) else f"{x:.2f}" for x in scores)
        plan.detail = (f"gave up after {looks} look{'s' if looks > 1 else ''} "
                       f"(confidence x margin: {shown}; {rule}); best look: {plan.detail}")
        plan.looks, plan.look_scores = looks, scores
        return plan

    def _plan_fused_looks(self, look: Callable[[int], RGBDView | None],
                          q_current: np.ndarray | None, max_looks: int,
                          policy: LookAgainPolicy, world: dict) -> GraspPlan:
        """:meth:`plan_looks` with the looks combined (see there)."""
        seen: list[tuple[RGBDView, PoseEstimate]] = []
        scores: list[float] = []
        current: GraspPlan | None = None   # the plan of the latest estimate (or failure)
        for i in range(max_looks):
            query = look(i)
            if query is None:
                scores.append(float("nan"))
                continue
            plan = self._estimated(query)
            if plan.pose is None or plan.decline_reason is not None:
                scores.append(float("nan"))
                current = current if current is not None and current.pose is not None else plan
                continue
            seen.append((query, plan.pose))
            if len(seen) > 1:
                t0 = time.perf_counter()
                plan.pose = self.fuse_looks(seen)
                plan.timing_ms["fuse"] = 1000 * (time.perf_counter() - t0)
            scores.append(LookAgainPolicy.score(plan.pose))
            current = plan
            if policy.accepts(plan.pose):
                plan = self._grasp_if_accepted(plan, policy, q_current, **world)
                plan.looks, plan.look_scores = i + 1, scores
                return plan
        final = self.config.fuse_final
        if current is not None and current.pose is not None and final.accepts(current.pose):
            plan = self._grasp_if_accepted(current, final, q_current, **world)
            plan.looks, plan.look_scores = max_looks, scores
            return plan
        if current is not None and current.pose is not None:
            current.decline_reason = LOW_CONFIDENCE
            current.detail = (f"not sure enough to grasp ({final.why_not(current.pose)}) "
                              f"after {len(seen)} look{'s' if len(seen) != 1 else ''} combined")
        return self._gave_up(current, max_looks, scores,
                             f"looks combined, accepted: {policy.describe()}, after the last: "
                             f"{final.describe()}")

    def fuse_looks(self, looks: Sequence[tuple[RGBDView, PoseEstimate]]) -> PoseEstimate:
        """The estimate of a static object from several looks at it, each judged in them all.

        The candidates are the ``config.fuse_candidates`` best distinct hypotheses of each
        look's estimate (its chosen pose first; the pose alone for an estimator that gives no
        hypotheses), mapped to the world by that look's ``T_world_cam``; each is scored in
        every look's view by the estimator's own selector and the best mean wins
        (:func:`coordar.selection.multiview.choose_across_views`).

        Args:
            looks: (view, estimate) pairs, the view with its ``T_world_cam``; the object must
                not have moved between them.

        Returns:
            a :class:`PoseEstimate` in the camera of the last look: ``T_cam_obj`` the chosen
            candidate, ``confidence`` its geometric consistency averaged over the views,
            ``margin`` how clearly its mean score beats the best different candidate's,
            ``hypotheses`` every candidate (in that camera) with its mean score,
            ``reference_index`` and ``inlier_ratio`` those of the chosen candidate's look.

        Raises:
            InputError: no looks, or a view without ``T_world_cam``.
        """
        looks = list(looks)
        if not looks:
            raise InputError("looks: need at least one (view, estimate) pair")
        candidates: list[np.ndarray] = []          # (4, 4) world poses
        origin: list[Hypothesis] = []              # the hypothesis each came from
        for k, (view, estimate) in enumerate(looks):
            if not isinstance(view, RGBDView) or view.T_world_cam is None:
                raise InputError(f"looks[{k}]: expected a view with T_world_cam set")
            chosen = Hypothesis(estimate.T_cam_obj, estimate.reference_index,
                                estimate.inlier_ratio, float("nan"))
            ranked = [chosen] + sorted(estimate.hypotheses, key=lambda h: -(
                h.score if np.isfinite(h.score) else -np.inf))
            diameter = estimate_diameter(view.depth, view.mask, view.K)
            keep = distinct_poses([h.T_cam_obj for h in ranked], diameter)
            for j in keep[:self.config.fuse_candidates]:
                candidates.append(view.T_world_cam @ ranked[j].T_cam_obj)
                origin.append(ranked[j])
        diameter = float(np.max(self.cloud.extent)) if len(self.cloud.points) else 0.1
        unique = distinct_poses(candidates, diameter)
        selector, selection = self._selection_settings()
        choice = choose_across_views([v for v, _ in looks],
                                     np.stack([candidates[j] for j in unique]),
                                     self.references, selector, selection,
                                     self.reference_set.surface(selection))
        T_cam_world = invert(looks[-1][0].T_world_cam)
        hypotheses = [replace(origin[j], T_cam_obj=T_cam_world @ candidates[j], score=float(s),
                              roc_map=None)
                      for j, s in zip(unique, choice.mean_scores)]
        best = hypotheses[choice.best]
        return PoseEstimate(T_cam_obj=best.T_cam_obj, reference_index=best.reference_index,
                            confidence=choice.confidence, inlier_ratio=best.inlier_ratio,
                            margin=choice.margin, hypotheses=hypotheses)

    def _selection_settings(self) -> tuple[str, SelectionConfig]:
        """The estimator's selector and tolerances (``config.selector``, ``config.selection``
        of a :class:`coordar.estimator.PoseEstimator`), else the estimator's defaults."""
        config = getattr(self.estimator, "config", None)
        selector = getattr(config, "selector", None)
        selection = getattr(config, "selection", None)
        return (selector if isinstance(selector, str) else "fused+color",
                selection if isinstance(selection, SelectionConfig) else SelectionConfig())

    # ----------------------------------------------------------------------------- selection
    def _aligned(self, T_world_obj: np.ndarray, candidates: list[GraspCandidate]) -> np.ndarray:
        """(M, 3) candidate approaches (object frame) turned about their closing axes toward
        straight down by at most ``align_max_deg``."""
        down_obj = T_world_obj[:3, :3].T @ np.array([0.0, 0.0, -1.0])          # (3,)
        R = np.stack([c.T_obj_grip[:3, :3] for c in candidates])               # (M, 3, 3)
        x, z = R[:, :, 0], R[:, :, 2]                                           # (M, 3) each
        limit = np.deg2rad(self.config.align_max_deg)
        phi = np.clip(np.arctan2(x @ down_obj, z @ down_obj), -limit, limit)    # (M,)
        return np.cos(phi)[:, None] * z + np.sin(phi)[:, None] * x              # (M, 3)

    def candidates_for(self, T_world_obj: np.ndarray) -> list[GraspCandidate]:
        """The build-time candidates plus, when ``runtime_seeds`` > 0, candidates synthesised
        for this pose with gravity as the approach hint (so top-down grasps are always
        sampled densely, whatever side the object rests on)."""
        if self.config.runtime_seeds <= 0 or not self.candidates:
            return list(self.candidates)
        down_obj = check_transform(T_world_obj, "T_world_obj")[:3, :3].T @ np.array(
            [0.0, 0.0, -1.0])
        extra = synthesize_grasps(
            self.cloud, replace(self.config.grasp, seeds=self.config.runtime_seeds),
            approach_hint=down_obj, max_tilt_deg=self.config.max_tilt_deg)
        return list(self.candidates) + extra

    def ranked_world_grasps(self, T_world_obj: np.ndarray, T_world_base: np.ndarray | None = None,
                            support_height_m: float | None = None,
                            candidates: list[GraspCandidate] | None = None,
                            ) -> tuple[list[tuple[float, np.ndarray, GraspCandidate]], dict]:
        """Candidates mapped into the world and ranked, best first.

        Each candidate is first turned about its closing axis toward a vertical approach (by at
        most ``align_max_deg``; the turned grasp is re-checked on the cloud when it is tried).
        Approaches more than ``max_tilt_deg`` from straight down are dropped, and so are grasps
        whose open gripper would dip under the support plane (when one is known); each grasp is
        turned to the half-turn twin nearer the home wrist angle. The score mixes the
        candidate's own score with approach verticality (``top_down_weight``).

        Returns:
            (ranked, counts): (score, T_world_grip (4, 4), candidate) triples, where the
            candidate is still the unturned one, and how many candidates each filter removed.
        """
        T_world_obj = check_transform(T_world_obj, "T_world_obj")
        world = self._world(T_world_base, None, support_height_m)
        cfg = self.config
        cands = self.candidates if candidates is None else candidates
        if not cands:
            return [], {}
        z = self._aligned(T_world_obj, cands)                                   # (M, 3)
        y = np.stack([c.T_obj_grip[:3, 1] for c in cands])                      # (M, 3)
        # Level the closing axis (turn about the gripper x axis) by up to ``level_max_deg``
        # so that both fingertips are equally high above the table.
        down_obj = T_world_obj[:3, :3].T @ np.array([0.0, 0.0, -1.0])
        limit = np.deg2rad(cfg.level_max_deg)
        psi = np.clip(np.arctan2(-(y @ down_obj), z @ down_obj), -limit, limit)  # (M,)
        c_, s_ = np.cos(psi)[:, None], np.sin(psi)[:, None]
        y, z = c_ * y + s_ * z, c_ * z - s_ * y
        center = np.stack([c.center_obj for c in cands])                        # (M, 3)
        depth = np.array([c.depth_m for c in cands])                            # (M,)
        T_obj = np.zeros((len(z), 4, 4))
        T_obj[:, :3, 0], T_obj[:, :3, 1], T_obj[:, :3, 2] = np.cross(y, z), y, z
        T_obj[:, :3, 3] = center + depth[:, None] * z
        T_obj[:, 3, 3] = 1.0
        T = np.einsum("ij,mjk->mik", T_world_obj, T_obj)               # (M, 4, 4) world
        twin = (T[:, :3, 0] @ world.home_x_world) < 0                  # (M,)
        T[twin, :3, :2] *= -1.0                                        # half turn about z
        down = -T[:, 2, 2]                                             # approach . -z_world
        cos_tilt = np.cos(np.deg2rad(cfg.max_tilt_deg))
        keep = down >= cos_tilt
        counts = {"tilt": int((~keep).sum())}
        if world.plane is not None:
            # A grasp dipping under the table is backed off along its approach (shallower)
            # by up to ``max_backoff_m`` until it clears; the pads are re-checked when tried.
            preshape = np.array([c.preshape_m for c in cands])
            lowest = gripper_min_heights(T, preshape)
            deficit = world.plane.height_m + world.plane.clearance_m - lowest      # (M,)
            backoff = np.where(deficit > 0, deficit / np.maximum(down, 1e-6), 0.0) + np.where(
                deficit > 0, 1e-4, 0.0)
            clear = backoff <= cfg.max_backoff_m
            counts["support_plane"] = int((keep & ~clear).sum())
            keep &= clear
            T[:, :3, 3] -= backoff[:, None] * T[:, :3, 2]
        vertical = (down - cos_tilt) / (1.0 - cos_tilt)
        own = np.array([c.score for c in cands])
        score = (1 - cfg.top_down_weight) * own + cfg.top_down_weight * vertical
        order = [int(i) for i in np.argsort(-score, kind="stable") if keep[i]]
        return [(float(score[i]), T[i], cands[i]) for i in order], counts

    def select(self, plan: GraspPlan, T_world_obj: np.ndarray,
               q_current: np.ndarray | None = None, *, T_world_base: np.ndarray | None = None,
               collision_checker: ConfigurationChecker | None = None,
               support_height_m: float | None = None) -> GraspPlan:
        """Fill ``plan`` with the best reachable, collision-free grasp for an object at
        ``T_world_obj`` (or a decline reason). Usable with any pose source; keyword overrides
        as in :meth:`plan`."""
        cfg = self.config
        world = self._world(T_world_base, collision_checker, support_height_m)
        if plan.object_center_obj is None:
            plan.object_center_obj = self.cloud.center
        if plan.T_world_obj is None:
            plan.T_world_obj = check_transform(T_world_obj, "T_world_obj")
        if not self.candidates:
            plan.decline_reason = NO_GRASP_CANDIDATES
            plan.detail = ("no antipodal grasp fits the gripper's "
                           f"{cfg.grasp.max_opening_m * 100:.0f} cm opening")
            return plan
        q_seed = self.kin.home_q if q_current is None else self.kin.check_q(q_current)
        t0 = time.perf_counter()
        candidates = self.candidates_for(T_world_obj)
        plan.timing_ms["runtime_synthesis"] = 1000 * (time.perf_counter() - t0)
        ranked, reasons = self.ranked_world_grasps(T_world_obj, world.T_world_base,
                                                   support_height_m, candidates)
        reasons = {k: v for k, v in reasons.items() if v}
        T_obj_world = invert(T_world_obj)
        for score, T_world_grip, cand in diverse(ranked, cfg.max_tries):
            plan.tried += 1
            # The re-oriented (turned, levelled, backed-off) grasp must still hold on the cloud.
            z_obj = T_obj_world[:3, :3] @ T_world_grip[:3, 2]
            y_obj = T_obj_world[:3, :3] @ T_world_grip[:3, 1]
            origin_obj = T_obj_world[:3, :3] @ T_world_grip[:3, 3] + T_obj_world[:3, 3]
            depth = float((origin_obj - cand.center_obj) @ z_obj)
            turned = evaluate_grasp(self.cloud, cand, z_obj, cfg.grasp, depth_m=depth,
                                    y_axis=y_obj)
            if turned is None:
                reasons["turned_invalid"] = reasons.get("turned_invalid", 0) + 1
                continue
            # Squeezing an edge obliquely would twist the object in the hand: square it up.
            turned = square_up(self.cloud, turned, cfg.grasp)
            T_world_grip = T_world_obj @ turned.T_obj_grip
            if T_world_grip[:3, 0] @ world.home_x_world < 0:
                T_world_grip = flipped(T_world_grip)
            if world.plane is not None and not world.plane.gripper_clear(T_world_grip,
                                                                         turned.preshape_m):
                reasons["support_plane"] = reasons.get("support_plane", 0) + 1
                continue
            why = self._feasible(T_world_grip, turned.width_m, turned.preshape_m, q_seed, world)
            if isinstance(why, str):
                reasons[why] = reasons.get(why, 0) + 1
                continue
            plan.T_world_grip, plan.candidate = T_world_grip, turned
            plan.opening_m, plan.preshape_m = turned.width_m, turned.preshape_m
            plan.q_pregrasp, plan.q_grasp = why
            return plan
        plan.decline_reason = NO_REACHABLE_GRASP
        plan.detail = (f"{len(ranked)} of {len(candidates)} candidates approach from above "
                       f"clear of the table; tried {plan.tried}; rejected: {reasons or 'none'}")
        return plan

    def _feasible(self, T_world_grip: np.ndarray, width_m: float, preshape_m: float,
                  q_seed: np.ndarray, world: "_World") -> str | tuple[np.ndarray, np.ndarray]:
        """Joint angles (pre-grasp, grasp) of a feasible grasp, or why it is not."""
        cfg = self.config
        T_base_world = world.T_base_world
        T_pre = T_world_grip.copy()
        T_pre[:3, 3] -= cfg.pregrasp_distance_m * T_world_grip[:3, 2]
        grasp = self.kin.inverse(T_base_world @ T_world_grip, q_init=q_seed)
        if not grasp.success:
            return "ik"
        pre = self.kin.inverse(T_base_world @ T_pre, q_init=grasp.q)
        if not pre.success:
            return "ik"
        if world.checker is not None:
            path = [pre.q]
            for k in range(1, cfg.approach_checks + 1):
                T_mid = T_world_grip.copy()
                T_mid[:3, 3] = T_pre[:3, 3] + (T_world_grip[:3, 3] - T_pre[:3, 3]) * k / (
                    cfg.approach_checks + 1)
                mid = self.kin.inverse(T_base_world @ T_mid, q_init=pre.q)
                if mid.success:
                    path.append(mid.q)
            path.append(grasp.q)
            if any(world.checker.collides(q, preshape_m) for q in path):
                return "collision"
            # Closing: nothing else may sit between the fingers and the object.
            for opening in np.linspace(width_m, preshape_m, cfg.closing_checks + 1)[:-1]:
                if world.checker.collides(grasp.q, float(opening)):
                    return "closing_collision"
        return pre.q, grasp.q

    def object_points_world(self, T_world_obj: np.ndarray) -> np.ndarray:
        """The fused reference cloud (N, 3) placed at ``T_world_obj`` (metres)."""
        return transform_points(T_world_obj, self.cloud.points)
