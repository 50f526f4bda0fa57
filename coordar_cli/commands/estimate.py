"""``coordar estimate``: pose of the object in a query view from posed reference views.

Views are ``.npz`` files with the keys of :class:`coordar.types.RGBDView` (rgb HxWx3 uint8,
depth HxW float32 metres, mask HxW bool, K 3x3; references also T_cam_obj 4x4).

Example::

    coordar estimate --query q.npz --refs ref0.npz ref1.npz --out pose.json
"""

from __future__ import annotations

import argparse

from coordar_cli.commands._shared import add_estimator_arguments, estimator_overrides


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--query", required=True, help="query view .npz")
    parser.add_argument("--refs", required=True, nargs="+", help="reference view .npz files")
    from coordar.estimator import EstimatorConfig
    from coordar.selection import SELECTORS

    default = EstimatorConfig().selector
    parser.add_argument("--selector", default=default,
                        choices=SELECTORS,
                        help=f"how to choose among hypotheses (default {default})")
    add_estimator_arguments(parser)
    parser.add_argument("--no-icp", action="store_true",
                        help="skip the gated ICP refinement (on by default)")
    parser.add_argument("--out", default=None, help="write the result as JSON here")


def run(args: argparse.Namespace) -> int:
    import json
    import sys

    import numpy as np

    from coordar.estimator import PoseEstimator
    from coordar.types import LookAgainPolicy, RGBDView

    query = RGBDView.load(args.query)
    refs = [RGBDView.load(p) for p in args.refs]
    est = PoseEstimator.from_pretrained(args.checkpoint, refine_icp=not args.no_icp,
                                        **estimator_overrides(args))
    result = est.estimate(query, refs, selector=args.selector)
    report = {
        "T_cam_obj": np.round(result.T_cam_obj, 6).tolist(),
        "reference_index": result.reference_index,
        "confidence": round(result.confidence, 4),
        "margin": round(result.margin, 4),
        "inlier_ratio": round(result.inlier_ratio, 4),
        "hypotheses": [{"reference_index": h.reference_index, "score": round(h.score, 4),
                        "inlier_ratio": round(h.inlier_ratio, 4)} for h in result.hypotheses],
        "skipped": {str(k): v for k, v in result.skipped.items()},
        "timing_ms": {k: round(v, 1) for k, v in result.timing_ms.items()},
    }
    text = json.dumps(report, indent=2)
    print(text)
    policy = LookAgainPolicy.calibrated(len(refs))
    why = policy.why_not(result)
    if why is not None:
        print(f"note: {why} (the calibrated rule for {len(refs)} reference"
              f"{'s' if len(refs) > 1 else ''}: {policy.describe()}): take another view or add "
              "references before acting on it", file=sys.stderr)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0
