"""Example 5: first-frame pose tracking (the paper's protocol) on a simulated camera sequence.

    python examples/05_tracking.py [--frames 12] [--checkpoint PATH] [--quick]

A camera circles a held-out object on a cluttered table. Frame 0 is the only reference (its
object pose known, as after registering the object once); every later frame is estimated from
frame 0 alone, and scored with ADD / ADD-S: recall at 0.1 x diameter and the AUC over 0-10 cm.
``coordar track`` is the full version of this script (more frames, plots, JSON).
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=12, help="frames, reference included")
    parser.add_argument("--object", default="duck", help="held-out object (default duck)")
    parser.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    parser.add_argument("--out", default="out/examples/05", help="where the plot goes")
    parser.add_argument("--quick", action="store_true", help="3 frames, small images")
    args = parser.parse_args(argv)

    from coordar.estimator import PoseEstimator
    from coordar.geometry.transforms import invert
    from coordar.bench.tracking import track_first_frame
    from coordar.viz import plot_tracking
    from sim_scenes import build_scene, camera_intrinsics, library, load_model_points, orbit_pose

    n = 3 if args.quick else args.frames
    width, height = (320, 240) if args.quick else (640, 480)
    lib = library("test")
    record = next(r for r in lib.objects if r.name == args.object)

    # the sequence: the camera sweeps 60 degrees of azimuth around the object
    scene = build_scene(record, seed=4, distractors=lib.objects)
    try:
        K = camera_intrinsics(width, height, fov_y_deg=45.0)
        centre = scene.target_center()
        cameras = [orbit_pose(centre, 0.3, azimuth=np.deg2rad(60.0 * i / (n - 1)),
                              elevation=np.deg2rad(45.0)) for i in range(n)]
        frames = [scene.view(T_world_cam, K, width, height) for T_world_cam in cameras]
        T_world_obj = scene.object_pose(scene.target)       # the object does not move
    finally:
        scene.close()
    truth = [invert(T_world_cam) @ T_world_obj for T_world_cam in cameras]

    estimator = PoseEstimator.from_pretrained(args.checkpoint)
    result = track_first_frame(
        estimator, reference=frames[0], queries=frames[1:], ground_truth=truth[1:],
        model_points=load_model_points(record), diameter_m=record.diameter_m,
        symmetric=record.symmetric,
        progress=lambda f: print(f"frame {f.index}: ADD {f.add_over_diameter:.3f} d, "
                                 f"{f.rot_err_deg:.1f} deg, {f.trans_err_mm:.1f} mm"))
    s = result.summary()           # percent, the keys of coordar.metrics.summarize_errors
    print(f"ADD AUC {s['auc_add']:.1f}, ADD-S AUC {s['auc_adds']:.1f}, "
          f"ADD recall at 0.1 d {s['add_recall']:.1f} %")
    path = plot_tracking([f.index for f in result.frames],
                         [f.add_over_diameter for f in result.frames],
                         [f.rot_err_deg for f in result.frames],
                         [f.trans_err_mm for f in result.frames],
                         [f.angle_from_reference_deg for f in result.frames],
                         os.path.join(args.out, "errors.png"))
    print(f"wrote {path}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
