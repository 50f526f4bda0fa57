"""graspkit: pose-driven pick-and-place with a Franka Panda in PyBullet and Pinocchio IK.

Uses coordar only through its public types (``RGBDView`` in, ``PoseEstimate`` out) and its
geometry helpers, and sim_scenes for objects, scenes and reference views.

The robotics component (:mod:`graspkit.pipeline`)::

    from graspkit import GraspPipeline
    pipeline = GraspPipeline(references, estimator, T_world_base=T_world_base,
                             support_height_m=0.0)       # fuses the views, makes grasp candidates
    plan = pipeline.plan_frame(rgb, depth, mask, K, T_world_cam)
    plan.ok, plan.decline_reason         # e.g. (False, "low_confidence")
    plan.pose                            # the PoseEstimate
    plan.T_world_grip, plan.opening_m    # gripper (panda_grasptarget) pose, object width (m)

Modules, in pipeline order: :mod:`~graspkit.kinematics` (Pinocchio FK, Jacobians, DLS IK),
:mod:`~graspkit.robot` (the Panda in PyBullet, gripper), :mod:`~graspkit.grasps` (model-free
antipodal grasps from reference views), :mod:`~graspkit.collision` (gripper vs points, plane,
PyBullet world), :mod:`~graspkit.pipeline`, :mod:`~graspkit.execution` (pick, hold, place),
:mod:`~graspkit.pose_sources` (gt / coordar / o3d), :mod:`~graspkit.tasks` (``pick`` and
``reorient``, where the pose matters, and their success criteria), :mod:`~graspkit.trials`,
:mod:`~graspkit.sensitivity` (success against injected pose error), and
:mod:`~graspkit.onboard` (reference views taken by a wrist camera on the hand, their poses
from the arm's kinematics)::

    from graspkit.onboard import load_onboarding, onboard
    onboarding = onboard(robot, sensor, search_point_base, obstacles)  # K views, T_cam_obj set
    references = load_onboarding("refs/").views                       # a saved set

The ``graspkit`` command (``graspkit trials ...``, ``graspkit sensitivity ...``,
``graspkit onboard ...``) is :mod:`coordar_cli.graspkit_main`.
"""

from graspkit.grasps import GraspCandidate, GraspConfig, fuse_reference_points, synthesize_grasps
from graspkit.kinematics import IKConfig, IKResult, PandaKinematics
from graspkit.onboard import (
    T_HAND_CAM, OnboardConfig, Onboarding, WristCamera, load_onboarding, save_onboarding,
)
from graspkit.pipeline import GraspPipeline, GraspPlan, PipelineConfig

__all__ = [
    "GraspCandidate", "GraspConfig", "GraspPipeline", "GraspPlan", "IKConfig", "IKResult",
    "OnboardConfig", "Onboarding", "PandaKinematics", "PipelineConfig", "T_HAND_CAM",
    "WristCamera", "fuse_reference_points", "load_onboarding", "save_onboarding",
    "synthesize_grasps",
]
