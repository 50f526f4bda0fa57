"""Example 1: the pose of an object from ONE reference view, with the views stored as .npz.

    python examples/01_single_reference.py                          # simulated views
    python examples/01_single_reference.py --ref ref.npz --query query.npz
    python examples/01_single_reference.py --quick --checkpoint runs/estimator/model

A view file is an ``.npz`` with the keys of ``coordar.RGBDView``:

    rgb        HxWx3 uint8
    depth      HxW float32, z-depth in METRES, 0 = no measurement
    mask       HxW bool, the object's visible pixels
    K          3x3 float64 pinhole intrinsics in pixels (OpenCV convention)
    T_cam_obj  4x4 float64 object pose in this camera (metres): required for the reference;
               in the query it is optional and, when present, used only to print the error

The object is novel: no CAD model is needed, only the posed reference view.
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np


def make_views(folder: str, quick: bool) -> tuple[str, str]:
    """Simulate a reference and a query of a held-out object and save them as .npz."""
    from sim_scenes import build_scene, camera_intrinsics, library, orbit_pose

    lib = library("test")                            # objects never seen in training
    duck = next(r for r in lib.objects if r.name == "duck")
    scene = build_scene(duck, seed=1, distractors=lib.objects)   # a cluttered table
    try:
        width, height = (320, 240) if quick else (640, 480)
        K = camera_intrinsics(width, height, fov_y_deg=45.0)
        centre = scene.target_center()
        # two cameras 30 degrees of azimuth apart; the views carry the simulator's T_cam_obj
        ref = scene.view(orbit_pose(centre, 0.30, azimuth=0.4, elevation=0.8), K, width, height)
        query = scene.view(orbit_pose(centre, 0.34, azimuth=0.4 + np.deg2rad(30), elevation=0.6),
                           K, width, height)
    finally:
        scene.close()
    os.makedirs(folder, exist_ok=True)
    ref_path, query_path = os.path.join(folder, "ref.npz"), os.path.join(folder, "query.npz")
    ref.save(ref_path)
    query.save(query_path)       # keeps T_cam_obj as ground truth; the estimator ignores it
    return ref_path, query_path


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--ref", help="reference view .npz (with T_cam_obj)")
    parser.add_argument("--query", help="query view .npz")
    parser.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    parser.add_argument("--out", default="out/examples/01", help="where files are written")
    parser.add_argument("--quick", action="store_true", help="small images (a smoke test)")
    args = parser.parse_args(argv)

    from coordar import RGBDView
    from coordar.estimator import PoseEstimator
    from coordar.geometry.transforms import rotation_angle, translation_distance

    if args.ref is None or args.query is None:
        print("no --ref/--query given: simulating a reference and a query with sim_scenes")
        args.ref, args.query = make_views(args.out, args.quick)
    reference = RGBDView.load(args.ref)          # validates shapes, dtypes and units
    query = RGBDView.load(args.query)

    # The network and its runtime knobs (steps=1: one generation pass, the default).
    estimator = PoseEstimator.from_pretrained(args.checkpoint, steps=1)
    result = estimator.estimate(query, [reference])

    np.set_printoptions(precision=4, suppress=True)
    print("T_cam_obj (object pose in the query camera, metres):")
    print(result.T_cam_obj)
    print(f"confidence {result.confidence:.2f}, RANSAC inliers {result.inlier_ratio:.2f}, "
          f"{result.timing_ms['total']:.0f} ms")
    if query.T_cam_obj is not None:              # a simulated query knows its true pose
        rot_deg = np.rad2deg(rotation_angle(result.T_cam_obj, query.T_cam_obj))
        trans_mm = 1e3 * translation_distance(result.T_cam_obj, query.T_cam_obj)
        print(f"error against the truth: {rot_deg:.1f} deg, {trans_mm:.1f} mm")
    os.makedirs(args.out, exist_ok=True)
    np.savetxt(os.path.join(args.out, "T_cam_obj.txt"), result.T_cam_obj)
    print(f"wrote {os.path.join(args.out, 'T_cam_obj.txt')}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
