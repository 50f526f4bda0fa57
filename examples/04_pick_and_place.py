"""Example 4: a pose-driven pick-and-place with a Franka Panda in PyBullet (graspkit).

    python examples/04_pick_and_place.py [--object duck] [--refs 8] [--checkpoint PATH] [--quick]

The robotics API in four calls:

1. reference views of the object (here: sim_scenes' registration station, two resting poses);
2. ``GraspPipeline(references, estimator, ...)``: built once per object; fuses the references
   into a cloud and synthesises antipodal grasps in the object frame (no CAD model);
3. ``pipeline.plan_frame(rgb, depth, mask, K, T_world_cam)`` per camera frame: estimates the
   pose, moves the grasps into the world, keeps a reachable, collision-free one, or declines
   with a reason (no_pose, low_confidence, no_grasp_candidates, no_reachable_grasp);
4. ``Executor.execute(...)``: pre-grasp, approach, close, lift, hold, place on the red spot.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--object", default="duck", help="held-out object (default duck)")
    parser.add_argument("--refs", type=int, default=8, help="reference views (default 8)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    parser.add_argument("--out", default="out/examples/04", help="where the snapshot goes")
    parser.add_argument("--quick", action="store_true", help="2 references (a smoke test)")
    args = parser.parse_args(argv)

    from coordar.estimator import PoseEstimator
    from coordar.viz import save_png
    from graspkit import GraspPipeline, PandaKinematics
    from graspkit.collision import PyBulletCollisionChecker
    from graspkit.execution import Executor
    from graspkit.trials import TrialConfig, build_world, capture_query, render_references
    from sim_scenes import library

    lib = library("test")
    record = next(r for r in lib.objects if r.name == args.object)
    config = TrialConfig(refs=2 if args.quick else args.refs)

    # 1. register the object
    references = render_references(record, config.refs, config.ref_size_px, seed=args.seed)

    # 2. the pipeline, once per object (any estimator with estimate(query, references) works)
    estimator = PoseEstimator.from_pretrained(args.checkpoint)
    kinematics = PandaKinematics()                  # Pinocchio model of the Panda
    pipeline = GraspPipeline(references, estimator, kinematics, config=config.pipeline)
    print(f"{len(pipeline.candidates)} grasp candidates from {len(references)} references "
          f"({pipeline.build_ms:.0f} ms)")

    # a world: the object among distractors on a table (z = 0), the Panda, a target spot
    rng = np.random.default_rng(args.seed)
    world = build_world(record, lib.objects, rng, config)
    try:
        frame = capture_query(world, config, rng)   # the robot camera's RGB-D + target mask
        if frame is None:
            print("the object is hidden from the camera; try another --seed")
            return 1

        # 3. plan from the raw camera arrays (the pose stays unknown to the pipeline)
        obstacles = [world.scene.table_id] + [b.body_id for b in world.scene.distractors]
        plan = pipeline.plan_frame(
            frame.rgb, frame.depth, frame.mask, frame.K, frame.T_world_cam,
            q_current=world.robot.arm_q(), T_world_base=world.robot.T_world_base,
            collision_checker=PyBulletCollisionChecker(world.robot, obstacles),
            support_height_m=0.0)
        if plan.pose is not None:
            T_world_obj = frame.T_world_cam @ plan.pose.T_cam_obj
            T_world_obj_true = world.scene.object_pose(world.scene.target)
            print(f"pose confidence {plan.pose.confidence:.2f}; object position in the world: "
                  f"estimated {np.round(T_world_obj[:3, 3], 3)} m, "
                  f"true {np.round(T_world_obj_true[:3, 3], 3)} m")
        if not plan.ok:
            print(f"declined: {plan.decline_reason} ({plan.detail})")
        else:
            print(f"grasp chosen after {plan.tried} candidates, object width "
                  f"{100 * plan.opening_m:.1f} cm")
            # 4. execute and judge
            executor = Executor(world.robot, kinematics, config.execution,
                                config.physics.timestep_s)
            result = executor.execute(plan.T_world_grip, plan.opening_m,
                                      world.scene.target.body_id, world.place_xy,
                                      object_center_world=plan.object_center_world,
                                      q_pregrasp=plan.q_pregrasp, preshape_m=plan.preshape_m)
            print(f"picked {result.picked}, placed {result.placed}"
                  + (f" ({100 * result.place_error_m:.1f} cm from the spot)"
                     if result.placed else f", failure: {result.failure}"))
        snapshot = world.scene.render(frame.T_world_cam, frame.K, *config.camera_size_px).rgb
        print(f"wrote {save_png(os.path.join(args.out, 'after.png'), snapshot)}")
    finally:
        world.scene.close()
    return 0


if __name__ == "__main__":
    sys.exit(main())
