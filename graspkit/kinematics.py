"""Franka Panda kinematics with Pinocchio: an arm-only model, FK, frame Jacobians and DLS IK.

Frames: every pose here is ``T_base_<frame>``, the frame in the robot base (``panda_link0``); the
caller composes with ``T_world_base``. Joint vector ``q`` is the 7 arm joints in radians (the
fingers are locked in this reduced model; they do not move any frame above ``panda_hand``).

The gripper frame is ``panda_grasptarget``: origin between the fingertips (``panda_hand`` +
0.105 m along z), z is the approach direction (palm to fingertips), y the closing axis (the
fingers move along +-y), x completes the right-handed frame.

Example:
    >>> kin = PandaKinematics()
    >>> T_base_grip = kin.forward(kin.home_q)
    >>> result = kin.inverse(T_base_grip, q_init=kin.home_q)
    >>> result.success
    True
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pybullet_data

from coordar.errors import InputError
from coordar.validation import check_transform

#: The URDF shared with PyBullet.
PANDA_URDF = os.path.join(pybullet_data.getDataPath(), "franka_panda", "panda.urdf")
#: Number of arm joints.
ARM_DOF = 7
#: The end-effector frame used for grasps (see the module docstring).
GRIPPER_FRAME = "panda_grasptarget"
#: A comfortable, well-conditioned posture: gripper pointing down in front of the base.
HOME_Q = np.array([0.0, -0.35, 0.0, -2.3, 0.0, 1.95, np.pi / 4])


@dataclass(frozen=True)
class IKConfig:
    """Damped-least-squares IK settings.

    Attributes:
        max_iterations: iterations per attempt.
        damping: lambda^2 of the damped pseudo-inverse (in m^2 / rad^2 units of the task error).
        step: fraction of the Newton step taken per iteration (0, 1].
        max_step_rad: largest joint change per iteration (radians), keeps steps in the
            linear regime.
        position_tol_m: convergence threshold on the position error (metres).
        rotation_tol_rad: convergence threshold on the orientation error (radians).
        posture_gain: gain of the null-space pull toward ``home_q`` (1/iteration).
        limit_margin_rad: solutions are kept this far inside the joint limits.
        restarts: extra attempts from seeded random configurations when the first fails.
        seed: seed of those restarts (they are deterministic).
    """

    max_iterations: int = 200
    damping: float = 1e-5
    step: float = 1.0
    max_step_rad: float = 0.3
    position_tol_m: float = 1e-4
    rotation_tol_rad: float = 1e-3
    posture_gain: float = 0.05
    limit_margin_rad: float = 1e-3
    restarts: int = 8
    seed: int = 0


@dataclass(frozen=True)
class IKResult:
    """Outcome of :meth:`PandaKinematics.inverse`.

    Attributes:
        q: (7,) joint angles in radians (the best found, even when not converged).
        success: whether both tolerances were met within the joint limits.
        position_error_m: final position error of the frame origin (metres).
        rotation_error_rad: final geodesic orientation error (radians).
        iterations: total iterations over all attempts.
    """

    q: np.ndarray
    success: bool
    position_error_m: float
    rotation_error_rad: float
    iterations: int


class PandaKinematics:
    """Arm-only Pinocchio model of the Panda: FK, frame Jacobians and IK in the base frame.

    The object holds an immutable reduced ``pin.Model`` and one scratch ``pin.Data``; it is not
    thread-safe (make one per thread).

    Args:
        urdf_path: the Panda URDF (defaults to pybullet_data's, the one PyBullet loads).
        finger_opening_m: finger joint value the locked fingers are fixed at (does not affect
            frames at or above ``panda_hand``; affects only the finger link frames).
        home_q: (7,) posture the IK null space pulls toward.
        ik: IK settings.
    """

    def __init__(
        self, urdf_path: str = PANDA_URDF, finger_opening_m: float = 0.04,
        home_q: np.ndarray = HOME_Q, ik: IKConfig = IKConfig(),
    ) -> None:
        if not os.path.exists(urdf_path):
            raise InputError(f"urdf_path: no such file {urdf_path}")
        full = pin.buildModelFromUrdf(urdf_path)
        finger_ids = [full.getJointId(n) for n in ("panda_finger_joint1", "panda_finger_joint2")]
        q_ref = pin.neutral(full)
        q_ref[-2:] = finger_opening_m
        self.model: pin.Model = pin.buildReducedModel(full, finger_ids, q_ref)
        if self.model.nq != ARM_DOF:
            raise InputError(f"urdf_path: expected {ARM_DOF} arm joints, got {self.model.nq}")
        self.data: pin.Data = self.model.createData()
        self.lower = self.model.lowerPositionLimit.copy()
        self.upper = self.model.upperPositionLimit.copy()
        self.home_q = self.check_q(home_q, "home_q")
        self.ik_config = ik
        self._frame_ids: dict[str, int] = {}

    # ----------------------------------------------------------------------------------- basics
    def check_q(self, q: np.ndarray, name: str = "q") -> np.ndarray:
        """Validate a (7,) finite joint vector; returns float64."""
        q = np.asarray(q, dtype=np.float64)
        if q.shape != (ARM_DOF,):
            raise InputError(f"{name}: expected shape ({ARM_DOF},), got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise InputError(f"{name}: contains NaN or inf")
        return q

    def frame_id(self, frame: str) -> int:
        """Pinocchio index of a frame name (cached)."""
        if frame not in self._frame_ids:
            if not self.model.existFrame(frame):
                names = [f.name for f in self.model.frames]
                raise InputError(f"frame: unknown frame {frame!r}; known: {names}")
            self._frame_ids[frame] = self.model.getFrameId(frame)
        return self._frame_ids[frame]

    def within_limits(self, q: np.ndarray, margin_rad: float = 0.0) -> bool:
        """Whether every joint is inside its limits shrunk by ``margin_rad``."""
        q = self.check_q(q)
        return bool(np.all(q >= self.lower + margin_rad) and np.all(q <= self.upper - margin_rad))

    def random_q(self, rng: np.random.Generator, margin_rad: float = 0.05) -> np.ndarray:
        """A configuration drawn uniformly inside the joint limits (shrunk by ``margin_rad``)."""
        return rng.uniform(self.lower + margin_rad, self.upper - margin_rad)

    # --------------------------------------------------------------------------------------- FK
    def forward(self, q: np.ndarray, frame: str = GRIPPER_FRAME) -> np.ndarray:
        """Forward kinematics: ``T_base_frame`` (4x4, metres) at joint angles ``q`` (7,) rad."""
        q = self.check_q(q)
        fid = self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        return self.data.oMf[fid].homogeneous.copy()

    def frame_jacobian(
        self, q: np.ndarray, frame: str = GRIPPER_FRAME, reference: str = "local_world_aligned",
    ) -> np.ndarray:
        """Geometric Jacobian (6, 7) of ``frame``: rows ``[v; omega]`` (m/rad, rad/rad).

        Args:
            q: (7,) joint angles in radians.
            frame: frame name.
            reference: the frame the twist is expressed in:
                ``"local_world_aligned"`` - linear velocity of the frame origin and angular
                velocity, both in base-frame axes (``d p_base / dq`` for the top rows);
                ``"local"`` - the same twist in the frame's own axes;
                ``"world"`` - spatial twist in the base frame (linear part is the velocity of
                the point at the base origin).
        """
        q = self.check_q(q)
        frames = {
            "local_world_aligned": pin.ReferenceFrame.LOCAL_WORLD_ALIGNED,
            "local": pin.ReferenceFrame.LOCAL,
            "world": pin.ReferenceFrame.WORLD,
        }
        if reference not in frames:
            raise InputError(f"reference: expected one of {sorted(frames)}, got {reference!r}")
        fid = self.frame_id(frame)
        pin.computeJointJacobians(self.model, self.data, q)
        pin.updateFramePlacements(self.model, self.data)
        return pin.getFrameJacobian(self.model, self.data, fid, frames[reference]).copy()

    # --------------------------------------------------------------------------------------- IK
    def pose_error(self, q: np.ndarray, T_base_target: np.ndarray,
                   frame: str = GRIPPER_FRAME) -> np.ndarray:
        """The IK's task error (6,): ``log6(T_base_frame(q)^-1 T_base_target)`` as ``[v; w]``
        in the frame's LOCAL axes (metres, radians); zero at the target."""
        q = self.check_q(q)
        T_base_target = check_transform(T_base_target, "T_base_target")
        fid = self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        oMdes = pin.SE3(T_base_target[:3, :3], T_base_target[:3, 3])
        return pin.log6(self.data.oMf[fid].actInv(oMdes)).vector.copy()

    def pose_error_jacobian(self, q: np.ndarray, T_base_target: np.ndarray,
                            frame: str = GRIPPER_FRAME) -> np.ndarray:
        """``d pose_error / dq`` (6, 7): ``-Jlog6(err^-1) @ J_LOCAL`` (the DLS step solves
        ``-J dq = err``)."""
        q = self.check_q(q)
        T_base_target = check_transform(T_base_target, "T_base_target")
        fid = self.frame_id(frame)
        pin.framesForwardKinematics(self.model, self.data, q)
        oMdes = pin.SE3(T_base_target[:3, :3], T_base_target[:3, 3])
        fMdes = self.data.oMf[fid].actInv(oMdes)
        pin.computeJointJacobians(self.model, self.data, q)
        J = pin.getFrameJacobian(self.model, self.data, fid, pin.ReferenceFrame.LOCAL)
        return -pin.Jlog6(fMdes.inverse()) @ J

    def inverse(
        self, T_base_target: np.ndarray, q_init: np.ndarray | None = None,
        frame: str = GRIPPER_FRAME, config: IKConfig | None = None,
    ) -> IKResult:
        """Damped-least-squares IK with joint limits and a null-space pull toward ``home_q``.

        Iterates ``dq = J^T (J J^T + lambda I)^-1 e + (I - J^+ J) k (q_home - q)`` where ``e`` is
        the SE(3) log error of the frame in its LOCAL frame and ``J`` the matching Jacobian
        (``Jlog6 @ J_local``); joints are clamped into their limits after every step. When the
        first attempt (from ``q_init``, default ``home_q``) does not converge, deterministic
        random restarts follow. Returns the best attempt.

        Args:
            T_base_target: 4x4 desired pose of ``frame`` in the base frame (metres).
            q_init: (7,) starting joint angles (radians).
            frame: the controlled frame.
            config: overrides the IK settings given at construction.
        """
        cfg = config or self.ik_config
        T_base_target = check_transform(T_base_target, "T_base_target")
        q0 = self.home_q if q_init is None else self.check_q(q_init, "q_init")
        fid = self.frame_id(frame)
        oMdes = pin.SE3(T_base_target[:3, :3], T_base_target[:3, 3])
        rng = np.random.default_rng(cfg.seed)
        best: IKResult | None = None
        total = 0
        for attempt in range(1 + cfg.restarts):
            start = q0 if attempt == 0 else self.random_q(rng)
            result = self._solve(oMdes, start, fid, cfg)
            total += result.iterations
            if best is None or (result.success and not best.success) or (
                    result.success == best.success
                    and result.position_error_m + 0.1 * result.rotation_error_rad
                    < best.position_error_m + 0.1 * best.rotation_error_rad):
                best = result
            if best.success:
                break
        return IKResult(best.q, best.success, best.position_error_m, best.rotation_error_rad,
                        total)

    def _solve(self, oMdes: pin.SE3, q: np.ndarray, fid: int, cfg: IKConfig) -> IKResult:
        lo, hi = self.lower + cfg.limit_margin_rad, self.upper - cfg.limit_margin_rad
        q = np.clip(np.array(q, dtype=np.float64), lo, hi)
        eye6, eye7 = np.eye(6), np.eye(ARM_DOF)
        pos_err = rot_err = np.inf
        for it in range(1, cfg.max_iterations + 1):
            pin.framesForwardKinematics(self.model, self.data, q)
            fMdes = self.data.oMf[fid].actInv(oMdes)             # desired pose in the frame
            err = pin.log6(fMdes).vector                         # (6,) [v; w], LOCAL frame
            pos_err = float(np.linalg.norm(self.data.oMf[fid].translation - oMdes.translation))
            rot_err = float(np.linalg.norm(err[3:]))
            if pos_err < cfg.position_tol_m and rot_err < cfg.rotation_tol_rad:
                return IKResult(q, True, pos_err, rot_err, it - 1)
            pin.computeJointJacobians(self.model, self.data, q)
            J = pin.getFrameJacobian(self.model, self.data, fid, pin.ReferenceFrame.LOCAL)
            J = pin.Jlog6(fMdes.inverse()) @ J                  # (6, 7) = -pose_error_jacobian
            JJt = J @ J.T + cfg.damping * eye6                   # (6, 6)
            dq = J.T @ np.linalg.solve(JJt, err)                 # (7,)
            J_pinv = J.T @ np.linalg.solve(JJt, eye6)            # (7, 6)
            dq += (eye7 - J_pinv @ J) @ (cfg.posture_gain * (self.home_q - q))
            dq *= cfg.step
            biggest = np.max(np.abs(dq))
            if biggest > cfg.max_step_rad:
                dq *= cfg.max_step_rad / biggest
            q = np.clip(pin.integrate(self.model, q, dq), lo, hi)
        pin.framesForwardKinematics(self.model, self.data, q)
        fMdes = self.data.oMf[fid].actInv(oMdes)
        pos_err = float(np.linalg.norm(self.data.oMf[fid].translation - oMdes.translation))
        rot_err = float(np.linalg.norm(pin.log6(fMdes).vector[3:]))
        ok = pos_err < cfg.position_tol_m and rot_err < cfg.rotation_tol_rad
        return IKResult(q, ok, pos_err, rot_err, cfg.max_iterations)
