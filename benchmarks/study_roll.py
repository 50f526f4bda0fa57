"""Does the network see a rolled query as the same view? Its one-reference pose on cached
development cases, the query as rendered and rolled by one to three quarter turns about its
viewing direction.

A roll shows the camera the same surface, only turned in the image, so an estimator that matches
what it sees gets every roll of a query it gets right; a network that leans on where things
are in the crop gets the rolled ones wrong. The rolls are exact (the pixels permuted, the
intrinsics and the true pose turned with them, :func:`coordar.views.virtual.rolled_view`), and
only queries turned less than ``--max-rot-deg`` from their reference are used, so the roll is
what differs. The network alone as ``coordar bench --methods coordar`` runs it (one step,
RANSAC, no ICP, no virtual views, no flips); right means ADD(-S) < 0.1 d. The cases are those a
``coordar bench`` run cached, on the training objects with ``--dev``::

    coordar bench --objects train --dev --pairs 300 --seed 12 --refs 1 --methods coordar \\
        --out bench_out/dev300
    python benchmarks/study_roll.py bench_out/dev300/cases/<hash> --checkpoint shipped \\
        --checkpoint runs/campaign/model --limit 50
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
from dataclasses import replace

import numpy as np
import torch
from tqdm import tqdm

from coordar.bench.cases import BenchCase
from coordar.errors import EstimationError
from coordar.estimator import NETWORK_ALONE, PoseEstimator
from coordar.geometry.transforms import rotation_angle
from coordar.metrics import evaluate_pose
from coordar.views.virtual import rolled_view


def right_by_roll(estimator: PoseEstimator, case: BenchCase) -> list[bool]:
    """Whether the one-reference pose is right (ADD(-S) < 0.1 d) with the query rolled 0-3
    quarter turns."""
    out = []
    for k in range(4):
        truth = rolled_view(replace(case.query, T_cam_obj=case.T_cam_obj_gt), k)  # pose turned
        try:
            T_est = estimator.estimate(replace(truth, T_cam_obj=None),
                                       case.single_reference).T_cam_obj
        except EstimationError:
            T_est = None
        error = evaluate_pose(T_est, truth.T_cam_obj, case.model_points, case.diameter_m,
                              symmetric=case.symmetric).add_or_adds_m  # inf for a miss
        out.append(bool(error < 0.1 * case.diameter_m))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", help="folder of bench case_*.npz files (a development set)")
    parser.add_argument("--checkpoint", action="append", default=[],
                        help="a CoordAR checkpoint, or 'shipped' (repeatable; default shipped)")
    parser.add_argument("--max-rot-deg", type=float, default=45.0,
                        help="use the queries turned less than this from their reference")
    parser.add_argument("--limit", type=int, default=50, help="at most this many queries")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", default="", help="also write the rows here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    cases = []
    for path in sorted(glob.glob(os.path.join(args.cases, "case_*.npz"))):
        case = BenchCase.load(path)
        if np.degrees(rotation_angle(case.single_reference.T_cam_obj,
                                     case.T_cam_obj_gt)) < args.max_rot_deg:
            cases.append(case)
        if len(cases) >= args.limit:
            break
    if not cases:
        sys.exit(f"error: no case turned less than {args.max_rot_deg} degrees in {args.cases}")
    rows = []
    print(f"{len(cases)} queries turned < {args.max_rot_deg:g} degrees from their reference; "
          "right (%) with the query rolled by")
    print(f"{'checkpoint':40s} {'0':>6s} {'90':>6s} {'180':>6s} {'270':>6s}")
    for name in args.checkpoint or ["shipped"]:
        net = PoseEstimator.from_pretrained(None if name == "shipped" else name).net
        estimator = PoseEstimator(net, NETWORK_ALONE)
        right = np.array([right_by_roll(estimator, c)
                          for c in tqdm(cases, desc=os.path.basename(name), leave=False)])
        share = (100.0 * right.mean(axis=0)).tolist()
        rows.append({"checkpoint": name, "queries": len(cases), "right_by_roll": share})
        print(f"{name[-40:]:40s} " + " ".join(f"{s:6.1f}" for s in share))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"cases": args.cases, "max_rot_deg": args.max_rot_deg, "rows": rows}, f,
                      indent=1)


if __name__ == "__main__":
    main()
