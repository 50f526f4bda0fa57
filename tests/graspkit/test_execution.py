"""The executor's motions that matter to a held object: the transport speed and the release."""

import numpy as np
import pytest

from graspkit.execution import ExecutionConfig, Executor
from graspkit.kinematics import PandaKinematics


@pytest.fixture(scope="module")
def kin():
    return PandaKinematics()


def _recorded(robot, contacts):
    """``robot`` whose gripper commands are recorded and whose finger contacts with any body
    are ``contacts`` (a stand-in for the object the hand lets go of)."""
    commands = []
    command_gripper = robot.command_gripper

    def record(opening_m, force_n=None):
        commands.append(round(float(opening_m), 6))
        command_gripper(opening_m, force_n)

    robot.command_gripper = record
    robot.finger_contacts = lambda body: contacts
    return commands


def test_a_free_release_opens_only_by_the_margin(box_world, kin):
    commands = _recorded(box_world.robot, (False, False))
    executor = Executor(box_world.robot, kin, ExecutionConfig(release_margin_m=0.01))
    assert executor._release(box_world.box, opening_m=0.03, preshape_m=0.06) is False
    assert commands == [0.04]
    assert executor._steps == int(0.4 * 240)


def test_a_finger_still_touching_opens_to_the_preshape_before_the_retreat(box_world, kin):
    commands = _recorded(box_world.robot, (True, False))
    executor = Executor(box_world.robot, kin, ExecutionConfig(release_margin_m=0.01))
    assert executor._release(box_world.box, opening_m=0.03, preshape_m=0.06) is True
    assert commands == [0.04, 0.06]
    assert box_world.robot.opening() == pytest.approx(0.06, abs=2e-3)
    # nothing wider to open to: the first opening was already the pre-shape
    commands.clear()
    assert executor._release(box_world.box, opening_m=0.05, preshape_m=0.06) is False
    assert commands == [0.06]


@pytest.mark.parametrize("speed", [0.75, 1.5])
def test_the_transport_moves_at_its_own_joint_speed(box_world, kin, speed):
    """A 1.2 rad wrist turn takes 1.2 / speed seconds of quintic motion (then a short
    settle), and ends where it was sent."""
    robot = box_world.robot
    executor = Executor(robot, kin, ExecutionConfig(transport_speed_rad_s=speed))
    q_goal = robot.arm_q() + np.r_[0, 0, 0, 0, 0, 0, 1.2]
    error = executor._move_joints(q_goal, executor.config.transport_speed_rad_s)
    quintic = int(round(1.2 / speed * 240))
    assert quintic <= executor._steps <= quintic + int(0.5 * 240)
    assert error < 5e-3
    np.testing.assert_allclose(robot.arm_q(), q_goal, atol=5e-3)
