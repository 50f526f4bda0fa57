"""The Franka Panda in PyBullet: loading, joint control and a gripper that holds objects.

PyBullet joint indices of pybullet_data's ``franka_panda/panda.urdf``: 0-6 the arm, 9 and 10 the
fingers (0 to 0.04 m each, so the opening is their sum, at most 0.08 m), 8 ``panda_hand``,
11 ``panda_grasptarget`` (the gripper frame of :mod:`graspkit.kinematics`).

Gripper choices (measured, and confirmed by the ``gt`` trials, where every executed grasp of
100 held through the 1 s hold): the two fingers are tied by a gear constraint
(``gearRatio=-1``) so they close symmetrically (``tests/graspkit/test_pipeline.py``); each finger
is driven by position control with a 40 N force limit; finger pads have lateral friction 1.0
and spinning friction 0.1; the world runs 150 solver iterations at 240 Hz.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pybullet as p

from coordar.errors import InputError
from coordar.geometry.transforms import pose_to_transform, transform_to_pose
from coordar.validation import check_transform
from graspkit.kinematics import ARM_DOF, HOME_Q, PANDA_URDF

ARM_JOINTS = tuple(range(ARM_DOF))
FINGER_JOINTS = (9, 10)
HAND_LINK = 8
GRIPPER_LINK = 11
#: The widest the fingers open (metres, both fingers together).
MAX_OPENING_M = 0.08
#: Arm joint torque limits (N m) from the Panda datasheet / URDF.
ARM_TORQUE_LIMITS = (87.0, 87.0, 87.0, 87.0, 12.0, 12.0, 12.0)


@dataclass(frozen=True)
class PhysicsConfig:
    """World settings the grasps were tuned with.

    Attributes:
        timestep_s: simulation step (seconds).
        solver_iterations: constraint solver iterations per step.
        gravity: z gravity (m/s^2).
    """

    timestep_s: float = 1.0 / 240.0
    solver_iterations: int = 150
    gravity: float = -9.81


@dataclass(frozen=True)
class GripperConfig:
    """Finger settings.

    Attributes:
        finger_force_n: force limit of each finger's position motor (newtons).
        lateral_friction: finger pad lateral friction coefficient.
        spinning_friction: finger pad torsional friction coefficient.
        gear_max_force_n: force of the gear constraint that couples the fingers (newtons).
        finger_max_velocity: fastest finger motion (m/s).
    """

    finger_force_n: float = 40.0
    lateral_friction: float = 1.0
    spinning_friction: float = 0.1
    gear_max_force_n: float = 50.0
    finger_max_velocity: float = 0.2


def configure_physics(client: int, config: PhysicsConfig = PhysicsConfig()) -> None:
    """Apply :class:`PhysicsConfig` to a PyBullet client."""
    p.setGravity(0, 0, config.gravity, physicsClientId=client)
    p.setTimeStep(config.timestep_s, physicsClientId=client)
    p.setPhysicsEngineParameter(numSolverIterations=config.solver_iterations,
                                physicsClientId=client)


class PandaRobot:
    """A fixed-base Panda in a PyBullet world.

    Args:
        client: PyBullet physics client id.
        T_world_base: 4x4 pose of ``panda_link0`` in the world (metres).
        gripper: finger settings.
        home_q: (7,) arm posture the robot starts in.
    """

    def __init__(self, client: int, T_world_base: np.ndarray = np.eye(4),
                 gripper: GripperConfig = GripperConfig(), home_q: np.ndarray = HOME_Q) -> None:
        self.client = client
        self.T_world_base = check_transform(T_world_base, "T_world_base")
        self.gripper = gripper
        self.home_q = np.asarray(home_q, dtype=np.float64).copy()
        position, quaternion = transform_to_pose(self.T_world_base)
        self.body = p.loadURDF(PANDA_URDF, position.tolist(), quaternion.tolist(),
                               useFixedBase=True, physicsClientId=client)
        self.gear = p.createConstraint(self.body, FINGER_JOINTS[0], self.body, FINGER_JOINTS[1],
                                       jointType=p.JOINT_GEAR, jointAxis=[1, 0, 0],
                                       parentFramePosition=[0, 0, 0],
                                       childFramePosition=[0, 0, 0], physicsClientId=client)
        p.changeConstraint(self.gear, gearRatio=-1, erp=0.1, maxForce=gripper.gear_max_force_n,
                           physicsClientId=client)
        for j in FINGER_JOINTS:
            p.changeDynamics(self.body, j, lateralFriction=gripper.lateral_friction,
                             spinningFriction=gripper.spinning_friction,
                             physicsClientId=client)
        self.reset(self.home_q, MAX_OPENING_M)

    # ---------------------------------------------------------------------------------- state
    def reset(self, q: np.ndarray, opening_m: float = MAX_OPENING_M) -> None:
        """Teleport the arm to ``q`` (7,) rad and the fingers to ``opening_m``, at rest, and hold
        that posture with the motors."""
        q = self._check_q(q)
        half = float(np.clip(opening_m, 0.0, MAX_OPENING_M)) / 2.0
        for j, qj in zip(ARM_JOINTS, q):
            p.resetJointState(self.body, j, float(qj), 0.0, physicsClientId=self.client)
        for j in FINGER_JOINTS:
            p.resetJointState(self.body, j, half, 0.0, physicsClientId=self.client)
        self.command_arm(q)
        self.command_gripper(2 * half)

    def arm_q(self) -> np.ndarray:
        """Current arm joint angles (7,) in radians."""
        states = p.getJointStates(self.body, ARM_JOINTS, physicsClientId=self.client)
        return np.array([s[0] for s in states])

    def opening(self) -> float:
        """Current finger opening (metres, sum of both finger joints)."""
        states = p.getJointStates(self.body, FINGER_JOINTS, physicsClientId=self.client)
        return float(states[0][0] + states[1][0])

    def link_pose(self, link: int) -> np.ndarray:
        """``T_world_link`` (4x4) of a link frame (the URDF link frame, not its centre of mass)."""
        state = p.getLinkState(self.body, link, computeForwardKinematics=True,
                               physicsClientId=self.client)
        return pose_to_transform(state[4], state[5])

    def gripper_pose(self) -> np.ndarray:
        """``T_world_gripper`` (4x4) of ``panda_grasptarget``."""
        return self.link_pose(GRIPPER_LINK)

    # -------------------------------------------------------------------------------- control
    def command_arm(self, q: np.ndarray) -> None:
        """Set position targets (7,) rad for the arm motors (effective from the next step)."""
        q = self._check_q(q)
        p.setJointMotorControlArray(
            self.body, ARM_JOINTS, p.POSITION_CONTROL, targetPositions=q.tolist(),
            targetVelocities=[0.0] * ARM_DOF, forces=list(ARM_TORQUE_LIMITS),
            positionGains=[0.3] * ARM_DOF, velocityGains=[1.0] * ARM_DOF,
            physicsClientId=self.client)

    def command_gripper(self, opening_m: float, force_n: float | None = None) -> None:
        """Drive the fingers toward ``opening_m`` (metres, clipped to [0, 0.08]) with at most
        ``force_n`` per finger (default the configured finger force)."""
        half = float(np.clip(opening_m, 0.0, MAX_OPENING_M)) / 2.0
        force = self.gripper.finger_force_n if force_n is None else float(force_n)
        for j in FINGER_JOINTS:
            p.setJointMotorControl2(self.body, j, p.POSITION_CONTROL, targetPosition=half,
                                    force=force, maxVelocity=self.gripper.finger_max_velocity,
                                    physicsClientId=self.client)

    def finger_contacts(self, body: int) -> tuple[bool, bool]:
        """Whether the (left, right) finger touches ``body`` now (after the last step)."""
        return tuple(bool(p.getContactPoints(self.body, body, linkIndexA=j,
                                             physicsClientId=self.client))
                     for j in FINGER_JOINTS)

    def _check_q(self, q: np.ndarray) -> np.ndarray:
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (ARM_DOF,) or not np.all(np.isfinite(q)):
            raise InputError(f"q: expected {ARM_DOF} finite joint angles, got {q}")
        return q
