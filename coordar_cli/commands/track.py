"""``coordar track``: first-frame pose tracking on a simulated camera sequence.

The paper's protocol (:mod:`coordar.bench.tracking`): a camera moves around a held-out object
standing in a cluttered tabletop scene; the first frame is the only reference (its object pose
known); every later frame is estimated from that one reference alone and scored against the
ground truth. The camera sweeps ``--sweep-deg`` degrees of azimuth while its elevation and
distance oscillate gently, so the view moves progressively further from the reference.

Outputs under ``--out``: ``track.json`` (the run's settings, the summary and every frame),
``errors.png`` (ADD / diameter, rotation and translation errors and the camera's rotation from
the reference, over the frames) and ``frames.png`` (a few frames with the predicted pose box in
red and the ground truth in green).

Example::

    coordar track --frames 30 --seed 0 --checkpoint runs/estimator/model --out out/track
"""

from __future__ import annotations

import argparse
import sys
import time

from coordar_cli.commands._shared import add_estimator_arguments, estimator_overrides, int_at_least

#: The keys of ``track.json``.
REPORT_KEYS = ("object", "seed", "frames", "checkpoint", "camera", "summary", "per_frame",
               "pictures", "wall_s")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--out", default="out/track", help="output folder (default out/track)")
    parser.add_argument("--frames", type=int_at_least(2), default=30,
                        help="frames in the sequence, the reference included (default 30)")
    parser.add_argument("--seed", type=int, default=0, help="scene and camera seed (default 0)")
    parser.add_argument("--object", default="duck",
                        help="held-out object of the test split (default duck)")
    add_estimator_arguments(parser)
    parser.add_argument("--sweep-deg", type=float, default=90.0,
                        help="camera azimuth travelled over the sequence, degrees (default 90)")
    parser.add_argument("--no-depth-noise", action="store_true",
                        help="perfect depth (default: the sensor noise model is on)")
    parser.add_argument("--quick", action="store_true",
                        help="reduced run for smoke tests: at most 4 frames, 320x240 images")


def camera_path(n: int, centre, distance_m: float, sweep_deg: float, azimuth0: float):
    """``n`` camera poses ``T_world_cam`` looking at ``centre``: azimuth from ``azimuth0``
    (radians) over ``sweep_deg`` degrees, elevation 40 +- 12 degrees and distance +- 10 %
    oscillating once over the sequence."""
    import numpy as np

    from sim_scenes import orbit_pose

    poses = []
    for i in range(n):
        s = i / max(n - 1, 1)
        az = azimuth0 + np.deg2rad(sweep_deg) * s
        el = np.deg2rad(40.0 + 12.0 * np.sin(2 * np.pi * s))
        poses.append(orbit_pose(centre, distance_m * (1.0 + 0.1 * np.sin(np.pi * s)), az, el))
    return poses


def run(args: argparse.Namespace) -> int:
    import json
    import os

    import numpy as np

    from coordar import viz
    from coordar.errors import CheckpointError, InputError
    from coordar.estimator import PoseEstimator
    from coordar.geometry.transforms import invert
    from coordar.bench.tracking import track_first_frame
    from sim_scenes import build_scene, camera_intrinsics, library, load_model_points
    from sim_scenes.noise import DepthNoise

    t_start = time.perf_counter()
    n_frames = min(args.frames, 4) if args.quick else args.frames
    width, height = (320, 240) if args.quick else (640, 480)
    lib = library("test")
    record = next((r for r in lib.objects if r.name == args.object), None)
    if record is None:
        print(f"coordar track: no object {args.object!r} in the test split", file=sys.stderr)
        return 2
    overrides = estimator_overrides(args)
    try:
        est = PoseEstimator.from_pretrained(args.checkpoint, **overrides)
    except CheckpointError as exc:
        print(f"coordar track: cannot load the checkpoint: {exc}\n  pass --checkpoint PATH "
              "(e.g. runs/estimator/model)", file=sys.stderr)
        return 2
    if est.config.steps > est.net.config.num_tokens:
        print(f"coordar track: --steps {est.config.steps} is more than the "
              f"{est.net.config.num_tokens} tokens of the map", file=sys.stderr)
        return 2
    os.makedirs(args.out, exist_ok=True)
    print(f"CoordAR first-frame tracking: object {record.name} (diameter "
          f"{1e3 * record.diameter_m:.0f} mm), {n_frames} frames, camera sweep "
          f"{args.sweep_deg:g} deg, seed {args.seed}", flush=True)

    # the sequence: a settled cluttered scene and a camera moving around the object
    rng = np.random.default_rng(args.seed)
    K = camera_intrinsics(width, height, 45.0)
    distance = max(0.25, record.diameter_m * K[1, 1] / (0.25 * height))
    noise = None if args.no_depth_noise else DepthNoise()
    scene = build_scene(record, seed=args.seed, distractors=lib.objects)
    try:
        T_world_obj = scene.object_pose(scene.target)
        poses = camera_path(n_frames, scene.target_center(), distance, args.sweep_deg,
                            rng.uniform(0, 2 * np.pi))
        views = []
        for T_world_cam in poses:
            try:
                view = scene.view(T_world_cam, K, width, height, noise=noise, rng=rng)
            except InputError:  # the object is hidden from this camera
                view = None
            if view is not None and int(view.mask.sum()) < 50:
                view = None
            views.append(view)
    finally:
        scene.close()
    if views[0] is None:
        print(f"coordar track: the object is hidden in the first frame with seed {args.seed}; "
              "try another --seed", file=sys.stderr)
        return 1
    gts = [invert(T) @ T_world_obj for T in poses]
    print(f"rendered {n_frames} frames of {width}x{height} "
          f"({sum(v is None for v in views)} with the object hidden) in "
          f"{time.perf_counter() - t_start:.1f} s", flush=True)

    def progress(f) -> None:
        if f.estimated:
            print(f"  frame {f.index:3d}/{n_frames - 1}: {f.angle_from_reference_deg:5.1f} deg "
                  f"from the reference, ADD {f.add_over_diameter:.3f} d, rotation error "
                  f"{f.rot_err_deg:.1f} deg, translation error {f.trans_err_mm:.1f} mm "
                  f"({f.wall_ms / 1e3:.2f} s)", flush=True)
        else:
            print(f"  frame {f.index:3d}/{n_frames - 1}: no estimate ({f.failure})", flush=True)

    points = load_model_points(record, 2048)
    result = track_first_frame(est, views[0], views[1:], gts[1:], points, record.diameter_m,
                               symmetric=record.symmetric, progress=progress)
    summary = result.summary()

    pictures = {"errors": viz.plot_tracking(
        [f.index for f in result.frames], [f.add_over_diameter for f in result.frames],
        [f.rot_err_deg for f in result.frames], [f.trans_err_mm for f in result.frames],
        [f.angle_from_reference_deg for f in result.frames], os.path.join(args.out, "errors.png"),
        title=f"first-frame tracking of {record.name}: ADD AUC {summary['auc_add']:.1f}, "
              f"ADD-S AUC {summary['auc_adds']:.1f}")}
    pictures["frames"] = _frames_picture(os.path.join(args.out, "frames.png"), views, gts,
                                         result, points)
    wall = time.perf_counter() - t_start
    data = result.to_json()
    report = {
        "object": {"name": record.name, "diameter_m": record.diameter_m,
                   "symmetric": record.symmetric},
        "seed": args.seed, "frames": n_frames,
        "checkpoint": args.checkpoint or "shipped (coordar/checkpoints/coordar_small)",
        "camera": {"width": width, "height": height, "fov_y_deg": 45.0, "distance_m": distance,
                   "sweep_deg": args.sweep_deg, "depth_noise": noise is not None,
                   "steps": est.config.steps},
        "summary": data["summary"], "per_frame": data["frames"], "pictures": pictures,
        "wall_s": round(wall, 2),
    }
    with open(os.path.join(args.out, "track.json"), "w") as f:
        json.dump(report, f, indent=2)
    s = summary
    print(f"\nADD AUC {s['auc_add']:.1f}, ADD-S AUC {s['auc_adds']:.1f} (0-10 cm, percent); "
          f"ADD recall at 0.1 d {s['add_recall']:.1f} %, ADD-S {s['adds_recall']:.1f} %; "
          f"{int(s['missed'])} of {int(s['frames'])} frames without an estimate")
    if record.diameter_m < 0.1:
        print(f"  (the AUC thresholds run to 10 cm, beyond this object's "
              f"{100 * record.diameter_m:.1f} cm diameter: even wrong poses score on it; the "
              "recall at 0.1 d is the strict figure)")
    print(f"wrote {os.path.join(args.out, 'track.json')}, {pictures['errors']} and "
          f"{pictures['frames']} ({wall:.1f} s in all)")
    return 0


def _frames_picture(path, views, gts, result, points, count: int = 4) -> str:
    """Up to ``count`` frames (the reference and evenly spaced later ones), boxes drawn."""
    import numpy as np

    from coordar import viz

    corners = viz.box_corners(points)
    picks = sorted(set(np.linspace(0, len(views) - 1, min(count, len(views))).round()
                       .astype(int).tolist()))
    panels = []
    for i in picks:
        view = views[i]
        if view is None:
            panels.append(viz.caption(np.full((240, 240, 3), 60, np.uint8),
                                      f"frame {i}: object hidden"))
            continue
        img = viz.draw_pose_box(view.rgb, gts[i], view.K, corners, viz.GT_COLOR)
        text = f"frame {i}: reference"
        if i > 0:
            f = result.frames[i - 1]
            est = result.estimates[i - 1]
            if est is not None:
                img = viz.draw_pose_box(img, est.T_cam_obj, view.K, corners, viz.PRED_COLOR)
                text = f"frame {i}: ADD {f.add_over_diameter:.2f} d"
            else:
                text = f"frame {i}: no estimate"
        panels.append(viz.caption(viz.zoom_to_mask(img, view.mask, margin=2.5, size=240), text))
    return viz.save_png(path, viz.hstack(panels))
