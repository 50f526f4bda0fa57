"""A second resting pose for an onboarded object: turn it over with the arm, then link the frames.

After a first pass of views (:func:`graspkit.onboard.onboard`) the object's pose in the
onboarded frame is known exactly: it is the identity at the first pass's placement
``T_base_obj``. So the robot can grasp it with the ordinary grasp planner on the first pass's
references (:class:`graspkit.pipeline.GraspPipeline`), lift it, turn it about the (horizontal)
closing axis of the grasp, put it down where it was and let go (:func:`turn_over`, executed by
:class:`graspkit.execution.Executor`). A second pass of views
then sees the faces the first could not, the underside among them.

The grasp links the two placements of the object frame, from the measured joints alone::

    T_base_obj2 = T_base_hand(released) @ inv(T_base_hand(closed)) @ T_base_obj1

(:func:`link_frames`). The object can slip in the fingers and it settles after release, so the
link is refined by registering the second pass's fused points onto the first pass's
(:func:`refine_link`: point-to-plane ICP, :func:`coordar.pose.icp.icp_refine_batch`, from the
kinematic link and a few turned starts, coarse to fine) and checked before it is trusted: enough
of the second pass's points must lie on the first pass's surface (``min_overlap``), and few of
the first pass's points may float in front of a surface the second pass saw (``max_free_space``:
a wrong link puts points where the camera looked through empty space). A link that fails the
check is reported and not used.

The turn is chosen so that both the grasp and the place approach from above: a grasp whose
approach is tilted by ``grasp_tilt_deg`` from straight down is turned by one of ``angles_deg``
about its closing axis, which leaves the approach tilted to the other side at the place
(:func:`turned_placement`), and the object goes down with its lowest point on the table. Of the
turns the arm can place, the one on which the first pass's cloud would stand most stably is
taken (:func:`support_margin`: its centroid inside the support polygon of its new lowest points
by ``min_support_m``); an object put down on a face it does not stand on tips over as it is let
go, which the registration must then undo.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from typing import Sequence

import numpy as np
import pybullet as p
from scipy.spatial import cKDTree

from coordar.errors import InputError
from coordar.geometry.transforms import (
    axis_angle_to_matrix, invert, make_transform, transform_points,
)
from coordar.pose.icp import icp_refine_batch, surface_normals
from coordar.selection.free_space import nearest_depth, seen_through_pixels
from coordar.selection.render import pixels_of
from coordar.selection.surface import fused_reference_cloud
from coordar.types import RGBDView
from coordar.validation import check_positive, check_transform
from graspkit.collision import PlaneCheck, PyBulletCollisionChecker
from graspkit.execution import (
    DROPPED, IK_FAILURE, MISSED_GRASP, SLIPPED, ExecutionConfig, Executor,
)
from graspkit.kinematics import PandaKinematics
from graspkit.pipeline import GraspPipeline, GraspPlan, PipelineConfig
from graspkit.robot import PandaRobot

#: Why a turn-over gave up (``TurnOver.reason``), besides the executor's failure reasons.
NO_TURNABLE_GRASP = "no_turnable_grasp"


@dataclass(frozen=True)
class LinkConfig:
    """How the kinematic link is refined and checked (fractions of the object's diameter).

    Attributes:
        icp_distance_fractions: the ICP's correspondence distance at each stage, coarse to fine.
        iterations: Gauss-Newton steps per stage.
        start_angles_deg: besides the kinematic link, starts turned by each of these angles
            (both signs) about each axis of the object frame through the second cloud's centre.
        inlier_fraction, inlier_min_m: a second-pass point lies on the first pass's surface
            within ``max(inlier_min_m, inlier_fraction * diameter)``.
        min_overlap: the link is accepted only if at least this fraction of the second pass's
            points lie on the first pass's surface (the faces both passes saw).
        free_space_fraction, free_space_min_m: a first-pass point is in front of a second-pass
            depth pixel by more than ``max(free_space_min_m, free_space_fraction * diameter)``.
        max_free_space: the link is accepted only if at most this fraction of the first pass's
            points that project into a second-pass image are in front of what it saw there.
        max_points: points of each fused cloud used (seeded subsample).
    """

    icp_distance_fractions: tuple[float, ...] = (0.2, 0.1, 0.05, 0.025)
    iterations: int = 30
    start_angles_deg: tuple[float, ...] = (20.0,)
    inlier_fraction: float = 0.02
    inlier_min_m: float = 0.002
    min_overlap: float = 0.5
    free_space_fraction: float = 0.03
    free_space_min_m: float = 0.003
    max_free_space: float = 0.1
    max_points: int = 3000

    def __post_init__(self) -> None:
        if not self.icp_distance_fractions or min(self.icp_distance_fractions) <= 0:
            raise InputError(f"icp_distance_fractions: give at least one fraction > 0, got "
                             f"{self.icp_distance_fractions}")
        for name in ("inlier_fraction", "free_space_fraction"):
            if not getattr(self, name) > 0:
                raise InputError(f"{name}: must be positive, got {getattr(self, name)}")
        if not 0.0 <= self.min_overlap <= 1.0:
            raise InputError(f"min_overlap: must be in [0, 1], got {self.min_overlap}")
        if not 0.0 <= self.max_free_space <= 1.0:
            raise InputError(f"max_free_space: must be in [0, 1], got {self.max_free_space}")


@dataclass(frozen=True)
class TurnOverConfig:
    """How the object is turned onto another face (metres, degrees, seconds).

    Attributes:
        angles_deg: the turns about the grasp's closing axis (horizontal) considered; of
            those the arm can place, the one on which the object stands most stably
            (:func:`support_margin`) is taken.
        min_support_m: a turn is taken only if the object would stand on its new face with at
            least such a margin (metres) between its centroid and the edge of its support: the
            grasps allowing the first margin are tried first, then those allowing the next.
        grasp_tilt_deg: (min, max) tilt of the grasp's approach from straight down; the place
            approach is tilted by the turn minus it to the other side.
        max_place_tilt_deg: the place approach may be tilted at most this much.
        max_closing_tilt_deg: the closing axis (the turn axis) may rise at most this much above
            the horizontal.
        attempts: grasps tried whose place the executor could not plan, before giving up.
        settle_s: simulated time the object is left to settle after the arm backed off.
        pipeline: grasp selection settings (candidates are ranked by their own score, not
            turned toward vertical: a tilted approach is what the turn needs).
        execution: pick-and-place motion settings.
        link: how the link is refined and checked.
    """

    angles_deg: tuple[float, ...] = (90.0, 75.0, 105.0, 60.0, 120.0)
    min_support_m: tuple[float, ...] = (0.004, 0.0015)
    grasp_tilt_deg: tuple[float, float] = (30.0, 60.0)
    max_place_tilt_deg: float = 60.0
    max_closing_tilt_deg: float = 10.0
    attempts: int = 6
    settle_s: float = 1.0
    pipeline: PipelineConfig = PipelineConfig(align_max_deg=0.0, top_down_weight=0.0,
                                              runtime_seeds=0, max_tilt_deg=65.0)
    execution: ExecutionConfig = ExecutionConfig()
    link: LinkConfig = LinkConfig()

    def __post_init__(self) -> None:
        if not self.angles_deg or not all(0.0 < a <= 180.0 for a in self.angles_deg):
            raise InputError(f"angles_deg: give turns in (0, 180], got {self.angles_deg}")
        lo, hi = self.grasp_tilt_deg
        if not 0.0 <= lo <= hi < 90.0:
            raise InputError(f"grasp_tilt_deg: need 0 <= min <= max < 90, got "
                             f"{self.grasp_tilt_deg}")
        if not 0.0 < self.max_place_tilt_deg < 90.0:
            raise InputError(f"max_place_tilt_deg: must be in (0, 90), got "
                             f"{self.max_place_tilt_deg}")
        if not self.min_support_m:
            raise InputError("min_support_m: give at least one margin")
        if not isinstance(self.attempts, (int, np.integer)) or self.attempts < 1:
            raise InputError(f"attempts: must be an integer >= 1, got {self.attempts!r}")
        if self.settle_s < 0:
            raise InputError(f"settle_s: must be >= 0, got {self.settle_s}")


# ------------------------------------------------------------------------------ geometry
def link_frames(T_base_hand_closed: np.ndarray, T_base_hand_released: np.ndarray,
                T_base_obj: np.ndarray) -> np.ndarray:
    """The object frame after a pick-and-place, from the hand poses alone (4x4, metres):
    ``T_base_hand_released @ inv(T_base_hand_closed) @ T_base_obj``.

    The object is assumed rigidly held from the moment the fingers closed to the moment they
    opened: its pose in the hand, ``inv(T_base_hand_closed) @ T_base_obj``, is carried to where
    the hand let go.

    Args:
        T_base_hand_closed: 4x4 hand in the robot base when the fingers closed on the object.
        T_base_hand_released: 4x4 hand in the robot base just before they opened.
        T_base_obj: 4x4 object frame in the robot base before the grasp.
    """
    return (check_transform(T_base_hand_released, "T_base_hand_released")
            @ invert(check_transform(T_base_hand_closed, "T_base_hand_closed"))
            @ check_transform(T_base_obj, "T_base_obj"))


def turned_placement(T_world_grip: np.ndarray, points_world: np.ndarray, angle_rad: float,
                     support_z_m: float) -> tuple[np.ndarray, np.ndarray]:
    """Where the gripper puts a held object down turned by ``angle_rad`` about its closing axis.

    The turn is about the horizontal part of the gripper's closing axis (y) through the gripper
    origin, in the sense that leaves the approach pointing further down; then the object is
    moved so that its lowest point is on the plane ``z = support_z_m`` and the middle of its
    bounding box is over where it was.

    Args:
        T_world_grip: 4x4 gripper (``panda_grasptarget``) pose of the grasp (world, metres).
        points_world: (N, 3) the object's points at the grasp (world, metres).
        angle_rad: the turn (radians, > 0).
        support_z_m: the table's height (world z, metres).

    Returns:
        (T_world_grip_place, T_move): the gripper pose at the place, and the object's motion
        (``T_world_obj_placed = T_move @ T_world_obj``), both 4x4.
    """
    T = check_transform(T_world_grip, "T_world_grip")
    pts = np.asarray(points_world, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) == 0 or not np.all(np.isfinite(pts)):
        raise InputError(f"points_world: expected (N, 3) finite points, got {pts.shape}")
    if not (np.isfinite(angle_rad) and angle_rad > 0):
        raise InputError(f"angle_rad: must be positive, got {angle_rad}")
    if not np.isfinite(support_z_m):
        raise InputError(f"support_z_m: must be finite, got {support_z_m}")
    axis = T[:3, 1].copy()
    axis[2] = 0.0
    if np.linalg.norm(axis) < 1e-6:
        raise InputError("T_world_grip: the closing axis is vertical; no horizontal turn axis")
    axis /= np.linalg.norm(axis)
    origin = T[:3, 3]
    best = None
    for sign in (1.0, -1.0):
        R = axis_angle_to_matrix(axis, sign * float(angle_rad))
        down = -(R @ T[:3, 2])[2]                                  # approach . -z after turn
        if best is None or down > best[0] + 1e-12:
            best = (down, R)
    R = best[1]
    turn = make_transform(R, origin - R @ origin)                  # about the axis through origin
    moved = transform_points(turn, pts)
    before = 0.5 * (pts.min(axis=0) + pts.max(axis=0))
    after = 0.5 * (moved.min(axis=0) + moved.max(axis=0))
    shift = np.array([before[0] - after[0], before[1] - after[1],
                      support_z_m - moved[:, 2].min()])
    T_move = make_transform(np.eye(3), shift) @ turn
    return T_move @ T, T_move


def _tilt_deg(z_axis: np.ndarray) -> float:
    """Angle (degrees) of an approach direction (3,) from straight down."""
    return float(np.degrees(np.arccos(np.clip(-z_axis[2], -1.0, 1.0))))


# --------------------------------------------------------------------------- link check
@dataclass(frozen=True)
class LinkFit:
    """The refined link of a second pass and its check.

    Attributes:
        T_obj_kin: 4x4 correction: maps points of the kinematically linked frame into the
            first pass's object frame (identity = the kinematic link was right).
        overlap: fraction of the second pass's points on the first pass's surface.
        rmse_m: RMS distance of those points to the surface (metres).
        free_space: fraction of the first pass's points, among those projecting into a
            second-pass image, in front of what that image saw.
        accepted: whether the fit check passed.
        reason: why it was rejected ('' when accepted).
    """

    T_obj_kin: np.ndarray
    overlap: float
    rmse_m: float
    free_space: float
    accepted: bool
    reason: str = ""

    def as_dict(self) -> dict:
        """JSON-ready values."""
        return {"T_obj_kin": np.asarray(self.T_obj_kin).tolist(), "overlap": self.overlap,
                "rmse_m": self.rmse_m, "free_space": self.free_space,
                "accepted": self.accepted, "reason": self.reason}


def free_space_fraction(points_obj: np.ndarray, views: Sequence[RGBDView],
                        tolerance_m: float) -> float:
    """Fraction of object-frame points (N, 3), among those that project onto a pixel with depth
    in one of ``views`` (each posed, ``T_cam_obj``), that lie more than ``tolerance_m`` in front
    of the depth seen there: 0 when the points and the views agree."""
    tolerance_m = check_positive(tolerance_m, "tolerance_m")
    seen = violated = 0
    for i, view in enumerate(views):
        if view.T_cam_obj is None:
            raise InputError(f"views[{i}]: T_cam_obj is required")
        nearest = nearest_depth(view, 1)  # the depth at each pixel, inf where none
        u, v, z, inside = pixels_of(transform_points(view.T_cam_obj, points_obj), view.K,
                                    nearest.shape)
        seen += int((inside & np.isfinite(nearest[v, u])).sum())
        violated += int(seen_through_pixels(u, v, z, inside, nearest, tolerance_m).sum())
    return violated / seen if seen else 1.0


def refine_link(first: Sequence[RGBDView], second: Sequence[RGBDView], diameter_m: float,
                config: LinkConfig = LinkConfig()) -> LinkFit:
    """Register the second pass's views onto the first pass's and check the result.

    ICP of the second pass's fused points onto the first pass's, coarse to fine, from the
    kinematic link and from it turned by ``config.start_angles_deg`` (both signs) about each
    axis through the second cloud's centre; the result that puts the most second-pass points on
    the first pass's surface is kept and checked (``min_overlap``, ``max_free_space``).

    Args:
        first: the first pass's views, posed in the object frame (``T_cam_obj``).
        second: the second pass's views, posed through the kinematic link (``T_cam_obj`` in
            the linked frame).
        diameter_m: the object's (estimated) diameter, metres.
        config: ICP stages and acceptance thresholds.

    Returns:
        :class:`LinkFit`; ``T_obj_kin`` corrects each second-pass pose as
        ``T_cam_obj @ inv(T_obj_kin)`` and the linked frame as
        ``T_base_obj2 @ inv(T_obj_kin)``. Never raises for a poor fit: it is rejected.
    """
    diameter = check_positive(diameter_m, "diameter_m")
    if not first or not second:
        raise InputError("first, second: give at least one view of each pass")
    rng = np.random.default_rng(0)

    def cloud(views, name):
        pts = fused_reference_cloud(list(views))
        if len(pts) < 10:
            raise InputError(f"{name}: fewer than 10 object points in the views")
        if len(pts) > config.max_points:
            pts = pts[rng.choice(len(pts), config.max_points, replace=False)]
        return pts

    dst, src = cloud(first, "first"), cloud(second, "second")
    normals = surface_normals(dst, diameter)
    centre = src.mean(axis=0)
    starts = [np.eye(4)]
    for angle in config.start_angles_deg:
        for axis in np.eye(3):
            for sign in (1.0, -1.0):
                R = axis_angle_to_matrix(axis, sign * np.deg2rad(angle))
                starts.append(make_transform(R, centre - R @ centre))
    T = np.array(starts)
    for fraction in config.icp_distance_fractions:
        T = icp_refine_batch(src, dst, normals, T, diameter, max_distance_fraction=fraction,
                             iterations=config.iterations)
    tol = max(config.inlier_min_m, config.inlier_fraction * diameter)
    tree = cKDTree(dst)
    best = None
    for T_k in T:
        d, _ = tree.query(transform_points(T_k, src), distance_upper_bound=tol)
        inside = np.isfinite(d)
        overlap = float(inside.mean())
        rmse = float(np.sqrt(np.mean(d[inside] ** 2))) if inside.any() else float("inf")
        if best is None or overlap > best[1] + 1e-9:
            best = (T_k, overlap, rmse)
    T_obj_kin, overlap, rmse = best
    corrected = [replace(v, T_cam_obj=v.T_cam_obj @ invert(T_obj_kin)) for v in second]
    free = free_space_fraction(dst, corrected, max(config.free_space_min_m,
                                                   config.free_space_fraction * diameter))
    reasons = []
    if overlap < config.min_overlap:
        reasons.append(f"overlap {overlap:.2f} < {config.min_overlap}")
    if free > config.max_free_space:
        reasons.append(f"free space {free:.3f} > {config.max_free_space}")
    return LinkFit(T_obj_kin, overlap, rmse, free, not reasons, "; ".join(reasons))


def support_margin(points: np.ndarray, contact_m: float = 0.003) -> float:
    """How stably a rigid object with these surface points (N, 3) (world, metres, z up) stands
    on the plane under its lowest point: the distance (metres) from the points' centroid,
    seen from above, to the edge of the convex hull of the points within ``contact_m`` of the
    lowest (the support polygon); negative when outside (it tips over), ``-inf`` when the
    contact is a point or a line (it rolls)."""
    from scipy.spatial import ConvexHull, QhullError

    pts = np.asarray(points, dtype=np.float64)
    if pts.ndim != 2 or pts.shape[1] != 3 or len(pts) < 3 or not np.all(np.isfinite(pts)):
        raise InputError(f"points: expected (N >= 3, 3) finite points, got {pts.shape}")
    check_positive(contact_m, "contact_m")
    base = pts[pts[:, 2] <= pts[:, 2].min() + contact_m, :2]
    try:
        hull = ConvexHull(base)
    except (QhullError, ValueError):
        return float("-inf")
    # hull.equations: rows (a, b, c) with a x + b y + c <= 0 inside, (a, b) unit length
    com = pts[:, :2].mean(axis=0)
    return float(-(hull.equations[:, :2] @ com + hull.equations[:, 2]).max())


# ----------------------------------------------------------------------------- the robot
@dataclass
class TurnOver:
    """What happened when the arm turned the object over.

    Attributes:
        ok: the object was grasped, turned, put down and let go of, held throughout.
        reason: why not (:data:`NO_TURNABLE_GRASP`, or the executor's failure reason).
        detail: a human-readable explanation.
        q_closed, q_released: (7,) measured arm joints when the fingers closed and just before
            they opened (radians), when reached.
        T_move_planned: 4x4 the object motion the plan intended (base frame), when planned.
        angle_deg: the turn taken (degrees); support_margin_m: how stably the plan expected
            the object to stand after it (:func:`support_margin`, metres).
        tries: grasps whose place was planned.
    """

    ok: bool = False
    reason: str | None = None
    detail: str = ""
    q_closed: np.ndarray | None = None
    q_released: np.ndarray | None = None
    T_move_planned: np.ndarray | None = None
    angle_deg: float = float("nan")
    support_margin_m: float = float("nan")
    tries: int = 0
    stages: list[str] = field(default_factory=list)


def _not_estimating(query, references):
    raise InputError("the turn-over knows the object's pose; it never estimates one")


def turn_over(robot: PandaRobot, references: Sequence[RGBDView], T_base_obj: np.ndarray,
              object_body: int, obstacles: Sequence[int],
              kinematics: PandaKinematics | None = None,
              config: TurnOverConfig = TurnOverConfig(),
              timestep_s: float = 1.0 / 240.0) -> TurnOver:
    """Grasp the object at ``T_base_obj`` (its pose is the identity in the frame of
    ``references``), turn it about the grasp's closing axis onto a face it stands on (see the
    module docstring), put it down where it was, let go and back off; then leave it
    ``config.settle_s`` to settle.

    Args:
        robot: the Panda (physics configured, :func:`graspkit.robot.configure_physics`).
        references: views posed in the object frame (``T_cam_obj``): the grasp planner's cloud.
        T_base_obj: 4x4 object frame in the robot base (metres).
        object_body: PyBullet body of the object (the executor's contact signals: the fingers
            touching it, and it touching the table during the guarded lowering).
        obstacles: bodies the arm must not touch besides the object (the table).
        kinematics: the robot model. config: turn settings.
        timestep_s: the world's simulation step.

    Returns:
        :class:`TurnOver`; it never raises for a physical failure.
    """
    kin = kinematics or PandaKinematics()
    T_base_obj = check_transform(T_base_obj, "T_base_obj")
    T_world_obj = robot.T_world_base @ T_base_obj
    pipeline = GraspPipeline(references, _not_estimating, kin, robot.T_world_base,
                             config.pipeline,
                             PyBulletCollisionChecker(robot, [b for b in obstacles
                                                              if b != object_body]))
    points_world = pipeline.object_points_world(T_world_obj)
    support_z = float(np.percentile(points_world[:, 2], 0.5))
    pipeline.support_height_m = support_z
    plane = PlaneCheck(support_z, config.pipeline.support_clearance_m)
    lo, hi = config.grasp_tilt_deg
    sin_level = np.sin(np.deg2rad(config.max_closing_tilt_deg))
    sample = points_world[np.random.default_rng(0).choice(
        len(points_world), min(len(points_world), 1500), replace=False)]
    out = TurnOver()

    def best_turn(T_world_grip: np.ndarray, preshape_m: float):
        """(margin, angle_deg, T_world_grip_place, T_move) of the most stable placeable turn
        of a grasp, or None."""
        if abs(T_world_grip[2, 1]) > sin_level or not lo <= _tilt_deg(T_world_grip[:3, 2]) <= hi:
            return None
        best = None
        for angle in config.angles_deg:
            T_place, T_move = turned_placement(T_world_grip, sample, np.deg2rad(angle),
                                               support_z)
            if (_tilt_deg(T_place[:3, 2]) > config.max_place_tilt_deg
                    or not plane.gripper_clear(T_place, preshape_m)):
                continue
            margin = support_margin(transform_points(T_move, sample))
            if best is None or margin > best[0]:
                best = (margin, angle, T_place, T_move)
        return best

    turnable = []                                   # (margin, candidate)
    for c in pipeline.candidates:
        turn = best_turn(T_world_obj @ c.T_obj_grip, c.preshape_m)
        if turn is not None and turn[0] >= min(config.min_support_m):
            turnable.append((turn[0], c))
    executor = Executor(robot, kin, config.execution, timestep_s)
    refused: list[np.ndarray] = []                  # contact pairs that could not be turned
    for min_margin in config.min_support_m:
        pipeline.candidates = [c for m, c in turnable if m >= min_margin and not any(
            np.allclose(c.contacts_obj, pair, atol=1e-6) for pair in refused)]
        while pipeline.candidates and out.tries < config.attempts:
            plan = pipeline.select(GraspPlan(), T_world_obj, robot.arm_q())
            if not plan.ok:
                out.detail = plan.detail
                break
            out.tries += 1
            turn = best_turn(plan.T_world_grip, plan.preshape_m)
            result = None
            if turn is not None and turn[0] >= min_margin:
                margin, angle, T_place, T_move = turn
                centre = transform_points(T_move, points_world).mean(axis=0)
                result = executor.execute(plan.T_world_grip, plan.opening_m, object_body,
                                          centre[:2], q_pregrasp=plan.q_pregrasp,
                                          preshape_m=plan.preshape_m,
                                          T_world_grip_place=T_place)
            if result is None or (result.failure == IK_FAILURE
                                  and "planned" not in result.stages):
                # this contact pair cannot be turned from here: try another
                refused.append(plan.candidate.contacts_obj)
                pipeline.candidates = [c for c in pipeline.candidates if not np.allclose(
                    c.contacts_obj, refused[-1], atol=1e-6)]
                continue
            out.angle_deg, out.support_margin_m = float(angle), float(margin)
            out.stages = list(result.stages)
            out.q_closed, out.q_released = result.q_closed, result.q_released
            out.T_move_planned = invert(robot.T_world_base) @ T_move @ robot.T_world_base
            if result.failure in (MISSED_GRASP, SLIPPED, DROPPED) or result.q_released is None:
                out.reason = result.failure or DROPPED
                out.detail = f"the object was not held through the turn ({out.reason})"
                return out
            for _ in range(int(round(config.settle_s / timestep_s))):
                p.stepSimulation(physicsClientId=robot.client)
            out.ok = True
            return out
    out.reason = NO_TURNABLE_GRASP
    out.detail = (f"no grasp tilted {lo:g}-{hi:g} deg could turn the object onto a face it "
                  f"stands on within reach ({len(turnable)} candidates, {out.tries} tried"
                  + (f"; last: {out.detail}" if out.detail else "") + ")")
    return out
