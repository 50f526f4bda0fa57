"""Pick-and-place execution in PyBullet: pre-grasp, approach, close, lift, hold, move over the
target spot, place, release, retreat; with the success checks of the trials.

Success of a pick: the object's origin rises at least ``min_lift_m`` (10 cm) above where it
started and stays held for ``hold_s`` (1 s) with both fingers touching it. Success of the place:
after release and retreat, the object's centre (the middle of its world bounding box) lies
within ``place_tolerance_m`` (3 cm, in the table plane) of the target spot.

Failure reasons (strings, counted by the trials): ``ik_failure`` (no joint path for a stage),
``missed_grasp`` (the fingers closed without touching the object), ``slipped`` (not lifted or
not held through the hold), ``dropped`` (lost while moving to the target or lowering),
``missed_target`` (released too far from the spot).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np
import pybullet as p

from coordar.errors import InputError
from coordar.geometry.transforms import invert
from coordar.validation import check_transform
from graspkit.kinematics import IKConfig, PandaKinematics
from graspkit.robot import MAX_OPENING_M, PandaRobot

#: Failure reasons this module can report.
IK_FAILURE = "ik_failure"
MISSED_GRASP = "missed_grasp"
SLIPPED = "slipped"
DROPPED = "dropped"
MISSED_TARGET = "missed_target"


@dataclass(frozen=True)
class ExecutionConfig:
    """Motion and success settings (metres, seconds, radians).

    Attributes:
        pregrasp_distance_m: stand-off along the approach axis before the straight approach.
        lift_height_m: how high the gripper rises after closing (above the grasp pose).
        transport_height_m: gripper height above the grasp height while moving to the spot.
        place_clearance_m: the lowering aims this much higher than the object was picked...
        place_overshoot_m: ...and continues up to this much further down, stopping as soon as
            the object touches the table (a guarded move), where it is released.
        place_speed_m_s: speed of that guarded lowering.
        retreat_distance_m: backing-off distance after release, along the approach axis.
        cartesian_step_m: spacing of IK waypoints on straight-line segments.
        cartesian_speed_m_s: speed on straight-line segments.
        joint_speed_rad_s: largest joint speed on free joint-space moves.
        transport_speed_rad_s: the same while the object is held (the move over the spot,
            often a large wrist turn for a reorient): turned fast, a thin object slides out of
            a fingertip grasp and a concave one shifts onto a finger.
        settle_s: extra time allowed at the end of a move to reach the target.
        settle_tol_rad: a move is done when every joint is this close to its target.
        close_s: time given to the fingers to close.
        release_s: time given to the fingers to open.
        release_margin_m: at release the fingers open to the object's width plus this, and
            fully only after the retreat.
        grip_squeeze_m: the fingers are commanded this much narrower than the object so they
            keep squeezing with the force limit.
        min_lift_m: the pick counts when the object rose at least this much.
        hold_s: and stayed held this long with both fingers in contact.
        place_tolerance_m: the place counts within this horizontal distance of the spot.
        path_ik: IK settings for waypoints (no restarts, so paths stay continuous).
    """

    pregrasp_distance_m: float = 0.10
    lift_height_m: float = 0.15
    transport_height_m: float = 0.15
    place_clearance_m: float = 0.01
    place_overshoot_m: float = 0.02
    place_speed_m_s: float = 0.15
    retreat_distance_m: float = 0.10
    cartesian_step_m: float = 0.01
    cartesian_speed_m_s: float = 0.25
    joint_speed_rad_s: float = 1.5
    transport_speed_rad_s: float = 0.75
    settle_s: float = 0.5
    settle_tol_rad: float = 5e-3
    close_s: float = 0.5
    release_s: float = 0.4
    release_margin_m: float = 0.01
    grip_squeeze_m: float = 0.02
    min_lift_m: float = 0.10
    hold_s: float = 1.0
    place_tolerance_m: float = 0.03
    path_ik: IKConfig = IKConfig(restarts=0, max_iterations=100)


@dataclass
class ExecutionResult:
    """What happened when a grasp was executed.

    Attributes:
        picked: lifted >= ``min_lift_m`` and held ``hold_s`` with both fingers in contact.
        placed: released within ``place_tolerance_m`` of the spot (implies ``picked``).
        failure: the reason when not placed (see the module docstring), else None.
        lift_m: how far the object's origin rose at the end of the hold (metres).
        place_error_m: horizontal distance of the released object's centre to the spot, or NaN.
        sim_time_s: simulated time spent.
        stages: stage names reached, in order.
        q_closed: (7,) arm joint angles measured once the fingers closed on the object
            (radians), or None when the grasp was not reached.
        q_released: (7,) arm joint angles measured where the lowering stopped, just before
            the fingers opened (radians), or None when the object was not lowered.
    """

    picked: bool = False
    placed: bool = False
    failure: str | None = None
    lift_m: float = 0.0
    place_error_m: float = float("nan")
    sim_time_s: float = 0.0
    stages: list[str] = field(default_factory=list)
    q_closed: np.ndarray | None = None
    q_released: np.ndarray | None = None

    @property
    def success(self) -> bool:
        return self.placed


def translated(T: np.ndarray, offset_world: np.ndarray) -> np.ndarray:
    """``T`` moved by a world-frame offset (3,) in metres."""
    out = np.array(T, dtype=np.float64)
    out[:3, 3] += np.asarray(offset_world, dtype=np.float64)
    return out


class Executor:
    """Runs one pick-and-place with a :class:`PandaRobot` in its PyBullet world.

    State is explicit: the robot and the world are passed in; nothing else is assumed.

    Args:
        robot: the robot (its world's physics must be configured, see
            :func:`graspkit.robot.configure_physics`).
        kinematics: the Pinocchio model of the same robot.
        config: motion and success settings.
        timestep_s: the world's simulation step (seconds).
    """

    def __init__(self, robot: PandaRobot, kinematics: PandaKinematics,
                 config: ExecutionConfig = ExecutionConfig(), timestep_s: float = 1.0 / 240.0):
        self.robot = robot
        self.kin = kinematics
        self.config = config
        self.dt = float(timestep_s)
        self._T_base_world = invert(robot.T_world_base)
        self._steps = 0

    # ------------------------------------------------------------------------------- planning
    def _ik(self, T_world_grip: np.ndarray, q_seed: np.ndarray,
            config: IKConfig | None = None) -> np.ndarray | None:
        result = self.kin.inverse(self._T_base_world @ T_world_grip, q_init=q_seed,
                                  config=config or self.config.path_ik)
        return result.q if result.success else None

    def linear_path(self, T_start: np.ndarray, T_goal: np.ndarray,
                    q_start: np.ndarray) -> list[np.ndarray] | None:
        """Joint waypoints for a straight line of the gripper origin from ``T_start`` to
        ``T_goal`` (world, orientation of ``T_goal`` held throughout), each IK seeded by the
        previous; None when any waypoint fails or the joints jump (> 0.5 rad per step)."""
        distance = float(np.linalg.norm(T_goal[:3, 3] - T_start[:3, 3]))
        n = max(1, int(np.ceil(distance / self.config.cartesian_step_m)))
        path, q = [], np.asarray(q_start, dtype=np.float64)
        for i in range(1, n + 1):
            T = np.array(T_goal)
            T[:3, 3] = T_start[:3, 3] + (T_goal[:3, 3] - T_start[:3, 3]) * i / n
            q_next = self._ik(T, q)
            if q_next is None or np.max(np.abs(q_next - q)) > 0.5:
                return None
            path.append(q_next)
            q = q_next
        return path

    # ------------------------------------------------------------------------------- stepping
    def _step(self, n: int = 1) -> None:
        for _ in range(n):
            p.stepSimulation(physicsClientId=self.robot.client)
        self._steps += n

    def _move_joints(self, q_goal: np.ndarray, speed_rad_s: float | None = None) -> float:
        """Quintic joint-space move to ``q_goal`` at a mean speed of ``speed_rad_s`` on the
        joint that moves most (default ``joint_speed_rad_s``); returns the final max joint
        error (rad)."""
        q_start = self.robot.arm_q()
        speed = self.config.joint_speed_rad_s if speed_rad_s is None else float(speed_rad_s)
        duration_s = max(0.2, float(np.max(np.abs(q_goal - q_start))) / speed)
        n = max(1, int(round(duration_s / self.dt)))
        for i in range(1, n + 1):
            s = i / n
            blend = 10 * s ** 3 - 15 * s ** 4 + 6 * s ** 5
            self.robot.command_arm(q_start + (q_goal - q_start) * blend)
            self._step()
        return self._settle(q_goal)

    def _settle(self, q_goal: np.ndarray) -> float:
        self.robot.command_arm(q_goal)
        for _ in range(int(self.config.settle_s / self.dt)):
            err = float(np.max(np.abs(self.robot.arm_q() - q_goal)))
            if err < self.config.settle_tol_rad:
                return err
            self._step()
        return float(np.max(np.abs(self.robot.arm_q() - q_goal)))

    def _follow(self, path: list[np.ndarray], length_m: float,
                stop_when: Callable[[], bool] | None = None,
                speed_m_s: float | None = None) -> bool:
        """Track joint waypoints of a straight segment at the Cartesian speed.

        With ``stop_when``, it is checked every step and the arm halts where it is once it
        returns True (like a guarded move on a force signal); returns whether it stopped.
        """
        speed = speed_m_s or self.config.cartesian_speed_m_s
        total_steps = max(len(path), int(length_m / speed / self.dt))
        per = max(1, total_steps // len(path))
        q_prev = self.robot.arm_q()
        for q in path:
            for k in range(1, per + 1):
                self.robot.command_arm(q_prev + (q - q_prev) * k / per)
                self._step()
                if stop_when is not None and stop_when():
                    self.robot.command_arm(self.robot.arm_q())
                    return True
            q_prev = q
        self._settle(path[-1])
        return False

    def _touches_world(self, body: int) -> bool:
        """Whether ``body`` touches anything but the robot (the held object meets the table)."""
        return any(c[2] != self.robot.body
                   for c in p.getContactPoints(bodyA=body, physicsClientId=self.robot.client))

    def _object_z(self, body: int) -> float:
        return float(p.getBasePositionAndOrientation(body, physicsClientId=self.robot.client)[0][2])

    def _object_xy(self, body: int) -> np.ndarray:
        """The object's centre in the table plane: the middle of its world bounding box."""
        lo, hi = p.getAABB(body, physicsClientId=self.robot.client)
        return 0.5 * (np.array(lo[:2]) + np.array(hi[:2]))

    def _release(self, object_body: int, opening_m: float, preshape_m: float) -> bool:
        """Let go of the object: open to its width plus ``release_margin_m`` and, when a finger
        still touches it, on to the pre-shape opening; returns whether it had to.

        The fingers open only a little at first: an object that tips as it is let go would
        otherwise lean on a finger and be carried along as it opens (they open fully once the
        hand has backed off). A finger still touching after that sits in a hollow of the
        object, which the retreat would lift with it; the approach's opening was swept clear
        of the object, so the fingers go back to it before the retreat.
        """
        cfg = self.config
        first = min(MAX_OPENING_M, opening_m + cfg.release_margin_m)
        self.robot.command_gripper(first)
        self._step(int(cfg.release_s / self.dt))
        if not any(self.robot.finger_contacts(object_body)) or preshape_m <= first:
            return False
        self.robot.command_gripper(min(MAX_OPENING_M, preshape_m))
        self._step(int(cfg.release_s / self.dt))
        return True

    # ------------------------------------------------------------------------------ execution
    def execute(self, T_world_grip: np.ndarray, opening_m: float, object_body: int,
                place_xy: np.ndarray, object_center_world: np.ndarray | None = None,
                q_pregrasp: np.ndarray | None = None,
                preshape_m: float = MAX_OPENING_M,
                T_world_grip_place: np.ndarray | None = None) -> ExecutionResult:
        """Pick the object with the gripper at ``T_world_grip`` and place it at ``place_xy``.

        Args:
            T_world_grip: 4x4 gripper (``panda_grasptarget``) pose of the grasp (world, metres).
            opening_m: the object's width between the fingers (metres); the fingers approach
                opened to ``preshape_m`` and close on it.
            object_body: PyBullet body id of the object (used only to judge success).
            place_xy: (2,) target spot in the world (metres).
            object_center_world: (3,) where the robot believes the object's centre is at the
                grasp (world, from the pose estimate); the gripper moves so that this point
                lands over the spot. Default: the gripper origin is put over the spot.
            q_pregrasp: optional (7,) arm angles of the pre-grasp found by the planner (the IK
                seed of the pre-grasp, so the executor follows the planner's choice).
            preshape_m: finger opening during the approach (metres, default fully open).
            T_world_grip_place: optional 4x4 gripper pose at which the held object is put
                down (world, metres; e.g. :func:`graspkit.tasks.place_pose` for a target
                orientation). The lowering aims ``place_clearance_m`` above it. Default: the
                grasp pose moved horizontally so that ``object_center_world`` lands over
                ``place_xy``.

        Returns:
            :class:`ExecutionResult`; never raises for physical failures.
        """
        cfg = self.config
        T_world_grip = check_transform(T_world_grip, "T_world_grip")
        place_xy = np.asarray(place_xy, dtype=np.float64).reshape(-1)
        if place_xy.shape != (2,):
            raise InputError(f"place_xy: expected 2 values, got {place_xy.shape}")
        if not 0.0 < opening_m <= MAX_OPENING_M:
            raise InputError(f"opening_m: must be in (0, {MAX_OPENING_M}], got {opening_m}")
        self._steps = 0
        result = ExecutionResult()
        approach = T_world_grip[:3, 2]
        up = np.array([0.0, 0.0, 1.0])

        # Plan every segment before moving, so a missing path fails cleanly.
        T_pre = translated(T_world_grip, -cfg.pregrasp_distance_m * approach)
        q_home = self.robot.arm_q()
        q_pre_seed = q_pregrasp if q_pregrasp is not None else q_home
        q_pre = self._ik(T_pre, q_pre_seed, config=IKConfig())
        approach_path = None if q_pre is None else self.linear_path(T_pre, T_world_grip, q_pre)
        T_lift = translated(T_world_grip, cfg.lift_height_m * up)
        lift_path = None if approach_path is None else self.linear_path(
            T_world_grip, T_lift, approach_path[-1])
        if T_world_grip_place is None:
            believed = (T_world_grip[:3, 3] if object_center_world is None
                        else np.asarray(object_center_world, dtype=np.float64).reshape(3))
            T_world_grip_place = translated(T_world_grip, np.r_[place_xy - believed[:2], 0.0])
        else:
            T_world_grip_place = check_transform(T_world_grip_place, "T_world_grip_place")
        T_place = translated(T_world_grip_place, cfg.place_clearance_m * up)
        T_over = translated(T_place, cfg.transport_height_m * up)
        T_bottom = translated(T_place, -cfg.place_overshoot_m * up)
        q_over = None
        if lift_path is not None:
            # A free joint move follows, so any solution will do; a turned place (another yaw)
            # is often found from the home posture when the lifted one's seed fails.
            for q_seed in (lift_path[-1], self.kin.home_q):
                q_over = self._ik(T_over, q_seed, IKConfig())
                if q_over is not None:
                    break
        lower_path = None if q_over is None else self.linear_path(T_over, T_bottom, q_over)
        if lower_path is None:
            result.failure = IK_FAILURE
            return result
        result.stages.append("planned")

        # Pre-grasp and approach with the fingers pre-shaped.
        self.robot.command_gripper(max(preshape_m, opening_m))
        self._move_joints(q_pre)
        self._follow(approach_path, cfg.pregrasp_distance_m)
        result.stages.append("approached")

        # Close.
        z0 = self._object_z(object_body)
        self.robot.command_gripper(max(0.0, opening_m - cfg.grip_squeeze_m))
        self._step(int(cfg.close_s / self.dt))
        result.stages.append("closed")
        result.q_closed = self.robot.arm_q()
        if not any(self.robot.finger_contacts(object_body)):
            result.failure = MISSED_GRASP  # closed on air: the object was not where believed
            result.sim_time_s = self._steps * self.dt
            return result

        # Lift, then hold while checking both fingers stay in contact.
        self._follow(lift_path, cfg.lift_height_m)
        held = True
        for _ in range(int(cfg.hold_s / self.dt)):
            self._step()
            if not all(self.robot.finger_contacts(object_body)):
                held = False
                break
        result.lift_m = self._object_z(object_body) - z0
        result.picked = held and result.lift_m >= cfg.min_lift_m
        result.stages.append("lifted")
        if not result.picked:
            result.failure = SLIPPED
            result.sim_time_s = self._steps * self.dt
            return result

        # Transport over the spot and lower.
        self._move_joints(q_over, cfg.transport_speed_rad_s)
        if not any(self.robot.finger_contacts(object_body)):
            result.failure = DROPPED
        self._follow(lower_path, cfg.transport_height_m + cfg.place_clearance_m
                     + cfg.place_overshoot_m, stop_when=lambda: self._touches_world(object_body),
                     speed_m_s=cfg.place_speed_m_s)
        if not any(self.robot.finger_contacts(object_body)):
            result.failure = DROPPED
        result.stages.append("lowered")
        result.q_released = self.robot.arm_q()

        # Release and retreat (planned from wherever the guarded lowering stopped).
        if self._release(object_body, opening_m, preshape_m):
            result.stages.append("reopened")
        T_now = self.robot.gripper_pose()
        retreat_path = self.linear_path(
            T_now, translated(T_now, -cfg.retreat_distance_m * T_now[:3, 2]), self.robot.arm_q())
        if retreat_path is not None:
            self._follow(retreat_path, cfg.retreat_distance_m)
        self.robot.command_gripper(MAX_OPENING_M)
        self._step(int(0.3 / self.dt))
        result.stages.append("released")
        result.place_error_m = float(np.linalg.norm(self._object_xy(object_body) - place_xy))
        if result.failure is None:
            result.placed = result.place_error_m <= cfg.place_tolerance_m
            if not result.placed:
                result.failure = MISSED_TARGET
        result.sim_time_s = self._steps * self.dt
        return result
