"""Example 2: several reference views, one pose hypothesis each, and the selector that keeps one.

    python examples/02_multi_reference.py [--refs 8] [--resting-poses 1] [--checkpoint PATH] [--quick]

The references come from sim_scenes' registration station (the object alone on a plain surface,
cameras spread over the upper hemisphere, poses known; with ``--resting-poses 2`` the views are split
over two resting poses of the object, so the side it stood on can be seen too); the query is a
cluttered table. The estimator makes one hypothesis per reference and scores each with a
selector:

    miou             re-project every reference's points through the hypothesis and compare with
                     the query mask (mean IoU over the references); the paper's selector
    confidence       mean token probability x RANSAC inlier ratio
    miou+confidence  both
    oracle           smallest ADD against the ground truth: the benchmark's ceiling, it needs
                     the truth (coordar.bench.oracles), so no estimator offers it

The table printed at the end shows, per reference, each selector's score and the hypothesis's
true error (known here because the scene is simulated).
"""

from __future__ import annotations

import argparse
import copy
import json
import os
import sys

import numpy as np


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--refs", type=int, default=8, help="reference views (default 8)")
    parser.add_argument("--resting-poses", type=int, default=1,
                        help="resting poses of the object the references are split over")
    parser.add_argument("--object", default="mug", help="held-out object (default mug)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    parser.add_argument("--out", default="out/examples/02", help="where the table is written")
    parser.add_argument("--quick", action="store_true", help="3 references, small images")
    args = parser.parse_args(argv)

    from coordar.bench.oracles import oracle_select
    from coordar.estimator import PoseEstimator
    from coordar.geometry.transforms import rotation_angle
    from coordar.metrics import add
    from coordar.selection import select
    from sim_scenes import build_scene, camera_intrinsics, library, load_model_points, orbit_pose
    from sim_scenes.station import capture_references

    k = 3 if args.quick else args.refs
    width, height = (320, 240) if args.quick else (640, 480)
    lib = library("test")
    record = next(r for r in lib.objects if r.name == args.object)

    # 1. register the object: k posed views at the station
    references = capture_references(record, k=k, seed=args.seed, width=320, height=240,
                                    resting_poses=args.resting_poses)

    # 2. the query: the object somewhere on a cluttered table, seen by another camera
    scene = build_scene(record, seed=args.seed, distractors=lib.objects)
    try:
        K = camera_intrinsics(width, height, fov_y_deg=45.0)
        query = scene.view(orbit_pose(scene.target_center(), 0.4, azimuth=2.0, elevation=0.7),
                           K, width, height)
    finally:
        scene.close()
    T_gt = query.T_cam_obj          # ground truth, for the table below only

    # 3. one hypothesis per reference, selected by mIoU
    estimator = PoseEstimator.from_pretrained(args.checkpoint)
    result = estimator.estimate(query, references, selector="miou")
    stages = ", ".join(f"{s} {t:.0f} ms" for s, t in result.timing_ms.items() if s != "total")
    print(f"miou selected the hypothesis of reference {result.reference_index} "
          f"(confidence {result.confidence:.2f}; {result.timing_ms['total']:.0f} ms for {k} "
          f"references: {stages})")

    # 4. the same hypotheses under the other selectors (no new network pass: select() only
    #    re-scores the hypotheses; the oracle reads the ground truth and model points)
    points = load_model_points(record, 1024)
    scores = {"miou": [h.score for h in result.hypotheses]}
    chosen = {"miou": result.reference_index}
    for name in ("confidence", "miou+confidence", "oracle"):
        hyps = copy.deepcopy(result.hypotheses)
        best = (oracle_select(hyps, T_gt, points) if name == "oracle"
                else select(hyps, query, references, name))
        scores[name] = [h.score for h in hyps]
        chosen[name] = hyps[best].reference_index

    print(f"\n{'ref':>3} {'miou':>6} {'conf':>6} {'both':>6} {'rot err':>8} {'ADD/d':>6}")
    rows = []
    for i, h in enumerate(result.hypotheses):
        R, t = h.T_cam_obj[:3, :3], h.T_cam_obj[:3, 3]
        add_d = add(R, t, T_gt[:3, :3], T_gt[:3, 3], points) / record.diameter_m
        rot = np.rad2deg(rotation_angle(h.T_cam_obj, T_gt))
        print(f"{h.reference_index:>3} {scores['miou'][i]:6.3f} {scores['confidence'][i]:6.3f} "
              f"{scores['miou+confidence'][i]:6.3f} {rot:7.1f}° {add_d:6.3f}")
        rows.append({"reference_index": h.reference_index, "rot_err_deg": float(rot),
                     "add_over_diameter": float(add_d),
                     **{name: float(v[i]) for name, v in scores.items()}})
    print("\nchosen reference by selector: " + ", ".join(f"{n} -> {r}" for n, r in chosen.items()))
    if result.skipped:
        print(f"references without a hypothesis: {result.skipped}")
    os.makedirs(args.out, exist_ok=True)
    with open(os.path.join(args.out, "hypotheses.json"), "w") as f:
        json.dump({"chosen": chosen, "hypotheses": rows}, f, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
