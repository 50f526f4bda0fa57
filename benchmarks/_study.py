"""What the development-set studies share: their command line and the cached cases they read."""

from __future__ import annotations

import argparse
import glob
import os
import sys


def study_parser(doc: str, refs: bool = True) -> argparse.ArgumentParser:
    """The studies' common arguments: the cases folder, ``--checkpoint``, ``--limit`` and, with
    ``refs``, ``--refs`` (also run with this many references)."""
    parser = argparse.ArgumentParser(description=doc.split("\n")[0])
    parser.add_argument("cases", help="folder of bench case_*.npz files (a development set)")
    parser.add_argument("--checkpoint", default=None)
    parser.add_argument("--limit", type=int, default=0, help="first N cases only")
    if refs:
        parser.add_argument("--refs", type=int, default=1,
                            help="also run with this many references")
    return parser


def case_paths(args: argparse.Namespace) -> list[str]:
    """The sorted ``case_*.npz`` files of ``args.cases`` (the first ``args.limit`` when set);
    exits with status 2 and a message when there are none."""
    paths = sorted(glob.glob(os.path.join(args.cases, "case_*.npz")))[:args.limit or None]
    if not paths:
        print(f"error: no case_*.npz in {args.cases}", file=sys.stderr)
        sys.exit(2)
    return paths


def error_d(case, T_cam_obj) -> float:
    """ADD(-S) of a pose against the bench case's ground truth, as a fraction of its diameter
    (under 0.1 is right)."""
    from coordar.metrics import evaluate_pose

    return evaluate_pose(T_cam_obj, case.T_cam_obj_gt, case.model_points, case.diameter_m,
                         symmetric=case.symmetric).add_or_adds_m / case.diameter_m


def distinct_pool(estimator, case, refs: int):
    """The estimator's distinct hypotheses for a bench case with its first ``refs`` references,
    best shipped score first (``poses[0]`` is the shipped choice).

    Returns ``(poses, scores, diameter)``: a list of 4x4 ``T_cam_obj``, their selection scores
    (array), and the diameter estimated from the query (m) that told them apart; ``None`` when
    the estimator refused the case.
    """
    import numpy as np

    from coordar.errors import EstimationError
    from coordar.geometry.roc import estimate_diameter
    from coordar.pose.flips import distinct_poses

    query = case.query
    try:
        result = estimator.estimate(query, list(case.references[:refs]))
    except EstimationError:
        return None
    ranked = sorted(result.hypotheses, key=lambda h: -h.score)
    d = estimate_diameter(query.depth, query.mask, query.K)
    keep = distinct_poses([h.T_cam_obj for h in ranked], d)
    return [ranked[i].T_cam_obj for i in keep], np.array([ranked[i].score for i in keep]), d


def print_recall_rows(rows: dict[str, list[bool]], header: str) -> None:
    """A study's table: each row's recall in percent and its count of right cases."""
    import numpy as np

    print(f"{'selection':>22} {'ADD(-S)':>8}  ({header})")
    for name, hits in rows.items():
        print(f"{name:>22} {100 * np.mean(hits):8.1f}  ({sum(hits)})")
