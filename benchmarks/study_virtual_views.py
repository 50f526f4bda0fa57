"""Study: how many virtual views, turned how far, and which selector (coordar.views.virtual).

Runs the estimator once per benchmark case on the single reference plus a superset of virtual
views (every angle x every direction below), scores every hypothesis once (each selector score
and each ICP depend on that hypothesis alone), then reads off ADD(-S) recall at 0.1 d for
every subset of views and selector. Run it on a development set, never on the test split::

    coordar bench --objects train --dev --pairs 60 --refs 8 --seed 1 --methods coordar+icp \\
        --out bench_out/dev
    python benchmarks/study_virtual_views.py bench_out/dev/cases/<hash>

Prints one line per setting: overall recall, recall per rotation bin, network passes per query.
"""

from __future__ import annotations

import itertools
import sys

import numpy as np
from _study import case_paths, study_parser
from tqdm import tqdm

from coordar.bench.cases import BenchCase
from coordar.bench.report import ROTATION_BINS, rotation_bin
from coordar.errors import EstimationError
from coordar.estimator import PoseEstimator
from coordar.geometry.transforms import axis_angle_to_matrix
from coordar.metrics import evaluate_pose
from coordar.selection.consistency import fused_scores
from coordar.selection.fused_color import fused_color_scores
from coordar.selection.surface import fused_reference_surface
from coordar.types import Hypothesis
from coordar.views.virtual import turned_view

ANGLES = (30, 45, 60, 75, 90)
DIRECTIONS = 8  # axes every 45 degrees in the image plane


def case_hypotheses(est: PoseEstimator, case: BenchCase) -> list[dict]:
    """Every view's hypothesis on one case, with its scores and its error."""
    ref = case.single_reference
    views = [(0, 0, ref)]
    for angle, k in itertools.product(ANGLES, range(DIRECTIONS)):
        phi = 2 * np.pi * k / DIRECTIONS
        R = axis_angle_to_matrix([np.cos(phi), np.sin(phi), 0.0], np.deg2rad(angle))
        views.append((angle, k, turned_view(ref, R)))
    preds = est.predict(case.query, [v for _, _, v in views])
    cloud, colors = fused_reference_surface([ref])
    out = []
    for (angle, k, view), pred in zip(views, preds):
        try:
            sol = est.solve(pred, view, case.query, [ref], cloud)
        except EstimationError:
            continue
        h = Hypothesis(sol.T_query_obj, 0, sol.inlier_ratio, float(pred.token_confidence.mean()))
        fused = float(fused_scores([h], case.query, [ref], cloud=cloud)[0])
        color = float(fused_color_scores([h], case.query, [ref], (cloud, colors))[0])
        err = evaluate_pose(sol.T_query_obj, case.T_cam_obj_gt, case.model_points,
                            case.diameter_m, symmetric=case.symmetric).add_or_adds_m
        out.append({"angle": angle, "k": k, "fused": fused, "fused+color": color,
                    "ok": err < 0.1 * case.diameter_m})
    return out


def main() -> int:
    args = study_parser(__doc__, refs=False).parse_args()
    paths = case_paths(args)
    est = PoseEstimator.from_pretrained(args.checkpoint)
    rows = []
    for p in tqdm(paths, desc="cases"):
        case = BenchCase.load(p)
        rows.append((rotation_bin(case.rot_deg), case_hypotheses(est, case)))

    settings = [("none", ())]
    for count in (4, 8):
        step = DIRECTIONS // count
        for angles in ([a] for a in ANGLES):
            settings.append((f"{count} x {angles[0]}", tuple((a, k) for a in angles
                                                             for k in range(0, DIRECTIONS, step))))
        for pair in ((45, 90), (30, 60), (60, 90)):
            settings.append((f"{count} x {pair}", tuple((a, k) for a in pair
                                                        for k in range(0, DIRECTIONS, step))))
    bins = [b for b, _, _ in ROTATION_BINS]
    print(f"{'views':>14} {'selector':>12} {'passes':>6} {'ADD(-S)':>8} " +
          " ".join(f"{b:>7}" for b in bins))
    for name, keep in settings:
        allowed = {(0, 0)} | set(keep)
        for selector in ("fused", "fused+color"):
            hits, by_bin = [], {b: [] for b in bins}
            for b, hyps in rows:
                pool = [h for h in hyps if (h["angle"], h["k"]) in allowed]
                ok = bool(pool) and max(pool, key=lambda h: h[selector])["ok"]
                hits.append(ok)
                by_bin[b].append(ok)
            cells = " ".join(f"{100 * np.mean(by_bin[b]) if by_bin[b] else float('nan'):7.1f}"
                             for b in bins)
            print(f"{name:>14} {selector:>12} {len(allowed):6d} {100 * np.mean(hits):8.1f} "
                  f"{cells}")
    oracle = [any(h["ok"] for h in hyps) for _, hyps in rows]
    print(f"any view right (ceiling of the superset): {100 * np.mean(oracle):.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
