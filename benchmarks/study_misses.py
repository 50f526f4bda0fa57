"""What the network's misses are made of: its one-reference ROC maps on cached benchmark cases
against the true ones, by rotation bin.

For each case the network alone runs as ``coordar bench --methods coordar`` runs it (one step,
the robust fit, no ICP, no virtual views, no flips) and the true query ROC map is made from the
ground truth (:class:`coordar.bench.oracles.GroundTruthRocNet`, the same crops). Per bin it
prints:

- ``right``: poses with ADD(-S) < 0.1 d;
- ``right pixels only``: poses that would be right with RANSAC fed only the pixels whose
  predicted point lies within the RANSAC threshold (``inlier_fraction`` x the diameter) of the
  true one: what a perfect pixel weighting could win back, the pose solver's share of the misses;
- ``right pixels``: the median share of such pixels in right and in wrong estimates;
- ``under-turned``: of the wrong estimates, how many are turned less far from the reference than
  the truth, and the median estimated / true relative rotation (degrees).

The cases are those a ``coordar bench`` run cached, on the training objects with ``--dev``::

    coordar bench --objects train --dev --pairs 300 --seed 12 --refs 1 --methods coordar \\
        --out bench_out/dev300
    python benchmarks/study_misses.py bench_out/dev300/cases/<hash> --checkpoint shipped
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys

import numpy as np
import torch
from tqdm import tqdm

from coordar.bench.cases import BenchCase
from coordar.bench.oracles import GroundTruthRocNet
from coordar.bench.report import ROTATION_BINS, rotation_bin
from coordar.errors import EstimationError
from coordar.estimator import NETWORK_ALONE, PoseEstimator
from coordar.geometry.roc import RocFrame
from coordar.geometry.transforms import rotation_angle
from coordar.metrics import evaluate_pose
from coordar.pose.roc_solver import solve_pose_from_roc


def right_pixels(roc: np.ndarray, valid: np.ndarray, roc_true: np.ndarray,
                 valid_true: np.ndarray, frame: RocFrame, tol_fraction: float) -> np.ndarray:
    """(R, R) bool: pixels valid in both maps whose predicted reference-camera point lies within
    ``tol_fraction`` x ``frame.diameter`` of the true one.

    Args:
        roc, roc_true: (R, R, 3) predicted and true ROC maps (normalised reference coordinates).
        valid, valid_true: (R, R) bool, where each map holds a point.
        frame: the reference normalisation both maps are in.
        tol_fraction: the tolerance, a fraction of the diameter.
    """
    both = np.asarray(valid, bool) & np.asarray(valid_true, bool)
    out = np.zeros(both.shape, bool)
    error_m = np.linalg.norm(frame.from_roc(roc[both]) - frame.from_roc(roc_true[both]), axis=1)
    out[both] = error_m < tol_fraction * frame.diameter
    return out


def case_record(estimator: PoseEstimator, truth: GroundTruthRocNet, case: BenchCase) -> dict:
    """One case's facts: its rotation bin, whether the network's pose is right and whether RANSAC
    on its right pixels alone would be, the share of right pixels among the predicted ones, and
    the estimate's rotation from the reference (degrees; NaN without a pose)."""
    ref = case.single_reference
    truth.set_ground_truth(case.T_cam_obj_gt)
    pred = estimator.predict(case.query, [ref])[0]
    true_map = truth.predict_views([pred.reference_crop], [pred.query_crop])
    good = right_pixels(pred.roc, pred.valid, true_map.roc[0], true_map.mask[0], pred.frame,
                        estimator.config.ransac.inlier_fraction)

    def right(T) -> bool:
        error = evaluate_pose(T, case.T_cam_obj_gt, case.model_points, case.diameter_m,
                              symmetric=case.symmetric).add_or_adds_m  # inf for a miss
        return bool(error < 0.1 * case.diameter_m)

    try:
        T = estimator.solve(pred, ref).T_query_obj
    except EstimationError:
        T = None
    try:
        T_good = solve_pose_from_roc(pred.roc, good, pred.query_crop.depth, pred.query_crop.K,
                                     pred.frame, ref.T_cam_obj, ransac=estimator.config.ransac
                                     ).T_query_obj
    except EstimationError:
        T_good = None
    return {"case_id": case.case_id, "bin": rotation_bin(case.rot_deg), "rot_deg": case.rot_deg,
            "right": right(T), "right_with_right_pixels": right(T_good),
            "right_pixel_share": float(good.sum() / max(int(pred.valid.sum()), 1)),
            "estimated_rot_deg": (float(np.degrees(rotation_angle(ref.T_cam_obj, T)))
                                  if T is not None else float("nan"))}


def _median(records: list[dict], key: str, fmt: str) -> str:
    return fmt.format(np.median([r[key] for r in records])) if records else "-"


def misses_table(records: list[dict]) -> tuple[list[str], list[list[str]]]:
    """Columns and rows (one per rotation bin holding records, then ``all``) of
    :func:`case_record`'s records."""
    columns = ["rotation", "cases", "right", "right pixels only", "right pixels (right / wrong)",
               "under-turned", "wrong: estimated / true rotation"]
    rows = []
    for name in [b for b, _, _ in ROTATION_BINS] + ["all"]:
        recs = [r for r in records if name in ("all", r["bin"])]
        if not recs:
            continue
        ok = [r for r in recs if r["right"]]
        bad = [r for r in recs if not r["right"]]
        turned = [r for r in bad if np.isfinite(r["estimated_rot_deg"])]
        rows.append([
            name, str(len(recs)), str(len(ok)),
            str(sum(r["right_with_right_pixels"] for r in recs)),
            f"{_median(ok, 'right_pixel_share', '{:.0%}')} / "
            f"{_median(bad, 'right_pixel_share', '{:.0%}')}",
            f"{sum(r['estimated_rot_deg'] < r['rot_deg'] for r in turned)} of {len(bad)}",
            f"{_median(turned, 'estimated_rot_deg', '{:.0f}')} / "
            f"{_median(turned, 'rot_deg', '{:.0f}')}"])
    return columns, rows


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("cases", help="folder of bench case_*.npz files (a development set)")
    parser.add_argument("--checkpoint", default="shipped",
                        help="a CoordAR checkpoint, or 'shipped' (the default)")
    parser.add_argument("--limit", type=int, default=0, help="first N cases only")
    parser.add_argument("--threads", type=int, default=1)
    parser.add_argument("--json", default="", help="also write every case's record here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)
    paths = sorted(glob.glob(os.path.join(args.cases, "case_*.npz")))
    paths = paths[:args.limit] if args.limit else paths
    if not paths:
        sys.exit(f"error: no case_*.npz in {args.cases}")
    net = PoseEstimator.from_pretrained(
        None if args.checkpoint == "shipped" else args.checkpoint).net
    estimator = PoseEstimator(net, NETWORK_ALONE)
    truth = GroundTruthRocNet(net.config.resolution)
    records = [case_record(estimator, truth, BenchCase.load(p))
               for p in tqdm(paths, desc="cases", leave=False)]
    columns, rows = misses_table(records)
    widths = [max(len(str(x)) for x in col) for col in zip(columns, *rows)]
    for row in [columns, *rows]:
        print("  ".join(str(x).rjust(w) for x, w in zip(row, widths)))
    if args.json:
        with open(args.json, "w") as f:
            json.dump({"cases": args.cases, "checkpoint": args.checkpoint,
                       "records": records}, f, indent=1)


if __name__ == "__main__":
    main()
