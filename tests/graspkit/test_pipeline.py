"""The robot, the gripper, collision checks, the GraspPipeline API and the executor, in a tiny
table + Panda + box world."""

import numpy as np
import pybullet as p
import pytest

from coordar.errors import EstimationError, InputError
from coordar.geometry.transforms import make_transform
from coordar.types import LookAgainPolicy, PoseEstimate
from graspkit.collision import PyBulletCollisionChecker
from graspkit.execution import Executor
from graspkit.kinematics import PandaKinematics
from graspkit.pipeline import (
    LOW_CONFIDENCE, NO_GRASP_CANDIDATES, NO_POSE, GraspPipeline, PipelineConfig,
)
from graspkit.pose_sources import GroundTruthEstimator
from graspkit.robot import FINGER_JOINTS

from .conftest import BoxWorld, ROBOT_BASE, reference_views

BOX = (0.025, 0.02, 0.03)


@pytest.fixture(scope="module")
def kin():
    return PandaKinematics()


@pytest.fixture(scope="module")
def box_refs():
    return reference_views(BOX)


def test_gripper_fingers_close_symmetrically_with_the_gear(box_world):
    robot = box_world.robot
    robot.command_gripper(0.02)
    for _ in range(240):
        p.stepSimulation(physicsClientId=box_world.client)
    left, right = (p.getJointState(robot.body, j, physicsClientId=box_world.client)[0]
                   for j in FINGER_JOINTS)
    assert abs(left - right) < 1e-3
    assert robot.opening() == pytest.approx(0.02, abs=2e-3)


def test_convention_robot_gripper_pose_matches_pinocchio(box_world, kin):
    robot = box_world.robot
    q = kin.home_q + 0.1
    robot.reset(q)
    T_pin = ROBOT_BASE @ kin.forward(q)
    np.testing.assert_allclose(robot.gripper_pose(), T_pin, atol=1e-6)


def test_collision_checker_finds_the_table_and_leaves_the_state_untouched(box_world, kin):
    robot = box_world.robot
    checker = PyBulletCollisionChecker(robot, [box_world.table])
    q_home = robot.arm_q()
    assert checker.collides(q_home) == []
    # push the gripper 2 cm into the table, top-down
    T_low = make_transform(np.diag([1.0, -1.0, -1.0]), [0.0, 0.0, -0.01])
    q_low = kin.inverse(np.linalg.inv(ROBOT_BASE) @ T_low).q
    hits = checker.collides(q_low)
    assert hits and all(body == box_world.table for _, body in hits)
    np.testing.assert_allclose(robot.arm_q(), q_home, atol=1e-12)


@pytest.mark.slow
def test_gt_pose_grasp_of_a_box_succeeds(box_world, box_refs, kin):
    """The whole chain on a 5 x 4 x 6 cm box: references -> candidates -> GT pose -> grasp ->
    pick (>= 10 cm, held 1 s) -> place within 3 cm."""
    pipeline = GraspPipeline(box_refs, GroundTruthEstimator(), kin, T_world_base=ROBOT_BASE,
                             support_height_m=0.0)
    assert pipeline.candidates
    checker = PyBulletCollisionChecker(box_world.robot, [box_world.table])
    plan = pipeline.plan(box_world.query(), q_current=box_world.robot.arm_q(),
                         collision_checker=checker)
    assert plan.ok, plan.detail
    assert plan.T_world_grip[2, 2] < -0.5  # approaches from above
    assert 0.03 < plan.opening_m < 0.07
    result = Executor(box_world.robot, kin).execute(
        plan.T_world_grip, plan.opening_m, box_world.box, np.array([0.05, -0.25]),
        object_center_world=plan.object_center_world, q_pregrasp=plan.q_pregrasp,
        preshape_m=plan.preshape_m)
    assert result.picked and result.lift_m >= 0.10
    assert result.placed and result.place_error_m < 0.03, result
    assert result.failure is None


@pytest.mark.slow
def test_pipeline_declines_low_confidence_and_estimator_failure(box_world, box_refs, kin):
    query = box_world.query()

    def shaky(q, refs):
        return PoseEstimate(T_cam_obj=q.T_cam_obj, reference_index=0, confidence=0.05,
                            inlier_ratio=0.1)

    def broken(q, refs):
        raise EstimationError("no hypothesis")

    plan = GraspPipeline(box_refs, shaky, kin, ROBOT_BASE,
                         PipelineConfig(look_again=LookAgainPolicy(min_confidence=0.3))).plan(query)
    assert not plan.ok and plan.decline_reason == LOW_CONFIDENCE and plan.pose is not None
    plan = GraspPipeline(box_refs, broken, kin, ROBOT_BASE).plan(query)
    assert plan.decline_reason == NO_POSE and "no hypothesis" in plan.detail


def test_pipeline_declines_an_object_too_wide_for_the_gripper(kin):
    world = BoxWorld(half_extents=(0.06, 0.055, 0.05))
    try:
        refs = reference_views((0.06, 0.055, 0.05))
        plan = GraspPipeline(refs, GroundTruthEstimator(), kin, ROBOT_BASE).plan(world.query())
        assert plan.decline_reason == NO_GRASP_CANDIDATES
        assert "8 cm" in plan.detail
    finally:
        world.close()


@pytest.mark.slow
def test_pipeline_validates_inputs(box_refs, kin):
    with pytest.raises(InputError, match="estimator"):
        GraspPipeline(box_refs, estimator=42)
    pipeline = GraspPipeline(box_refs, GroundTruthEstimator(), kin)
    from dataclasses import replace
    with pytest.raises(InputError, match="T_world_cam"):
        pipeline.plan(replace(box_refs[0], T_world_cam=None))


@pytest.mark.slow
def test_wrong_pose_closes_on_air_and_is_counted_as_missed_grasp(box_world, box_refs, kin):
    """A pose 8 cm off: the plan is made for where the box is believed to be, the fingers close
    on nothing, and the executor reports ``missed_grasp`` instead of crashing."""
    from graspkit.execution import MISSED_GRASP

    T_shift = make_transform(np.eye(3), [0.0, 0.08, 0.0])

    def off_by_8cm(q, refs):
        T_cam_obj = np.linalg.inv(q.T_world_cam) @ T_shift @ q.T_world_cam @ q.T_cam_obj
        return PoseEstimate(T_cam_obj=T_cam_obj, reference_index=0, confidence=0.9,
                            inlier_ratio=0.9)

    pipeline = GraspPipeline(box_refs, off_by_8cm, kin, T_world_base=ROBOT_BASE,
                             support_height_m=0.0)
    plan = pipeline.plan(box_world.query(), q_current=box_world.robot.arm_q())
    assert plan.ok, plan.detail
    result = Executor(box_world.robot, kin).execute(
        plan.T_world_grip, plan.opening_m, box_world.box, np.array([0.05, -0.25]),
        object_center_world=plan.object_center_world, q_pregrasp=plan.q_pregrasp,
        preshape_m=plan.preshape_m)
    assert result.failure == MISSED_GRASP and not result.picked


def test_diverse_skips_near_duplicates():
    from graspkit.pipeline import diverse

    T = make_transform(np.diag([1.0, -1.0, -1.0]), [0.4, 0.0, 0.05])
    near = T.copy()
    near[0, 3] += 0.002
    far = T.copy()
    far[0, 3] += 0.05
    ranked = [(0.9, T, None), (0.8, near, None), (0.7, far, None)]
    kept = diverse(ranked, 10)
    assert [k[0] for k in kept] == [0.9, 0.7]
    assert len(diverse(ranked, 1)) == 1
