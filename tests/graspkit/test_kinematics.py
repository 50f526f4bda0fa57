"""Pinocchio kinematics of the Panda: FK against PyBullet, Jacobians against finite differences,
DLS IK on sampled reachable targets."""

import numpy as np
import pinocchio as pin
import pybullet as p
import pytest

from coordar.errors import InputError
from coordar.geometry.transforms import make_transform, pose_to_transform, rotation_angle
from graspkit.kinematics import GRIPPER_FRAME, IKConfig, PANDA_URDF, PandaKinematics
from graspkit.robot import GRIPPER_LINK, HAND_LINK

LINKS = {"panda_link4": 3, "panda_link7": 6, "panda_link8": 7, "panda_hand": HAND_LINK,
         GRIPPER_FRAME: GRIPPER_LINK}


@pytest.fixture(scope="module")
def kin():
    return PandaKinematics()


@pytest.fixture(scope="module")
def bullet_panda():
    client = p.connect(p.DIRECT)
    T_world_base = make_transform(np.eye(3), [0.3, -0.2, 0.1])
    body = p.loadURDF(PANDA_URDF, [0.3, -0.2, 0.1], useFixedBase=True, physicsClientId=client)
    yield client, body, T_world_base
    p.disconnect(client)


def test_convention_fk_matches_pybullet_link_frames(kin, bullet_panda):
    """T_base_frame from Pinocchio equals PyBullet's link frame (getLinkState[4:6]) to < 1e-6 m."""
    client, body, T_world_base = bullet_panda
    rng = np.random.default_rng(1)
    for _ in range(15):
        q = kin.random_q(rng)
        for j, qj in enumerate(q):
            p.resetJointState(body, j, qj, physicsClientId=client)
        for name, link in LINKS.items():
            state = p.getLinkState(body, link, computeForwardKinematics=True,
                                   physicsClientId=client)
            T_world_link = pose_to_transform(state[4], state[5])
            T_pin = T_world_base @ kin.forward(q, name)
            assert np.linalg.norm(T_world_link[:3, 3] - T_pin[:3, 3]) < 1e-6, name
            assert rotation_angle(T_world_link, T_pin) < 1e-5, name


def test_convention_gripper_frame_is_hand_plus_105mm_along_z(kin):
    q = kin.home_q
    T_hand, T_grip = kin.forward(q, "panda_hand"), kin.forward(q, GRIPPER_FRAME)
    np.testing.assert_allclose(np.linalg.inv(T_hand) @ T_grip,
                               make_transform(np.eye(3), [0, 0, 0.105]), atol=1e-9)


@pytest.mark.parametrize("reference", ["local_world_aligned", "local", "world"])
def test_frame_jacobian_matches_finite_differences(kin, reference):
    """Each column is the frame's twist per unit joint motion, in the stated reference frame."""
    rng = np.random.default_rng(2)
    eps = 1e-6
    for _ in range(5):
        q = kin.random_q(rng)
        J = kin.frame_jacobian(q, GRIPPER_FRAME, reference)
        T0 = kin.forward(q)
        J_fd = np.zeros((6, 7))
        for k in range(7):
            dq = np.zeros(7)
            dq[k] = eps
            T1 = kin.forward(q + dq)
            if reference == "local":
                twist = pin.log6(pin.SE3(T0).actInv(pin.SE3(T1))).vector / eps
            elif reference == "world":
                twist = pin.log6(pin.SE3(T1) * pin.SE3(T0).inverse()).vector / eps
            else:  # origin velocity and angular velocity, both in base axes
                v = (T1[:3, 3] - T0[:3, 3]) / eps
                w = pin.log3(T1[:3, :3] @ T0[:3, :3].T) / eps
                twist = np.r_[v, w]
            J_fd[:, k] = twist
        np.testing.assert_allclose(J, J_fd, atol=1e-5)


def test_ik_task_jacobian_matches_finite_differences(kin):
    """The Jacobian the DLS step uses is the derivative of the IK's SE(3) log error."""
    rng = np.random.default_rng(5)
    eps = 1e-7
    for _ in range(5):
        q = kin.random_q(rng)
        T_target = kin.forward(kin.random_q(rng))
        J = kin.pose_error_jacobian(q, T_target)
        e0 = kin.pose_error(q, T_target)
        J_fd = np.stack([(kin.pose_error(q + eps * np.eye(7)[k], T_target) - e0) / eps
                         for k in range(7)], axis=1)
        np.testing.assert_allclose(J, J_fd, atol=2e-5)
    assert np.allclose(kin.pose_error(q, kin.forward(q)), 0.0, atol=1e-12)


def test_ik_reaches_sampled_reachable_targets_within_1mm(kin):
    rng = np.random.default_rng(3)
    failures, worst = 0, 0.0
    for _ in range(60):
        q_true = kin.random_q(rng, margin_rad=0.1)
        T = kin.forward(q_true)
        result = kin.inverse(T)
        if not result.success:
            failures += 1
            continue
        T_got = kin.forward(result.q)
        worst = max(worst, float(np.linalg.norm(T_got[:3, 3] - T[:3, 3])))
        assert rotation_angle(T_got, T) < 2e-3
        assert kin.within_limits(result.q)
    assert worst < 1e-3
    assert failures <= 2  # random configurations include near-singular, awkward ones


def test_ik_top_down_workspace_all_converge_near_home(kin):
    rng = np.random.default_rng(4)
    for _ in range(40):
        T = make_transform(np.diag([1.0, -1.0, -1.0]),
                           [rng.uniform(0.3, 0.7), rng.uniform(-0.3, 0.3), rng.uniform(0.02, 0.4)])
        result = kin.inverse(T)
        assert result.success and result.position_error_m < 1e-3
        assert result.iterations < 100


def test_ik_reports_failure_for_unreachable_target(kin):
    T = make_transform(np.eye(3), [2.0, 0.0, 0.5])
    result = kin.inverse(T, config=IKConfig(restarts=1))
    assert not result.success
    assert result.position_error_m > 0.5
    assert kin.within_limits(result.q)


def test_ik_posture_pull_prefers_home_among_redundant_solutions(kin):
    """With the null-space pull, the solution for the home pose itself stays at home."""
    T = kin.forward(kin.home_q)
    result = kin.inverse(T, q_init=kin.home_q + 0.05)
    assert result.success
    assert np.max(np.abs(result.q - kin.home_q)) < 0.05


def test_inputs_are_validated(kin):
    with pytest.raises(InputError, match="q"):
        kin.forward(np.zeros(6))
    with pytest.raises(InputError, match="frame"):
        kin.forward(kin.home_q, "no_such_frame")
    with pytest.raises(InputError, match="reference"):
        kin.frame_jacobian(kin.home_q, reference="body")
    with pytest.raises(InputError, match="T_base_target"):
        kin.inverse(np.eye(3))
