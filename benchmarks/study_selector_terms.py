"""Study: what each factor of the ``fused+color`` selector contributes, on cached benchmark cases.

Each case runs ``estimate()`` once with its single reference and, with ``--refs K``, once with
all K references (the default estimator: virtual views, symmetry flips). Every hypothesis then
gets the factors of :func:`coordar.selection.fused_color.fused_color_terms`, and the selection is re-read
with all factors (the shipped selector), with each factor left out in turn, and with the oracle
(the best hypothesis on offer). Prints ADD(-S) recall at 0.1 d per row::

    python benchmarks/study_selector_terms.py bench_out/dev/cases/<hash> --refs 8
"""

from __future__ import annotations

import sys

import numpy as np
from _study import case_paths, study_parser
from tqdm import tqdm

from coordar.bench.cases import BenchCase
from coordar.errors import EstimationError
from coordar.estimator import PoseEstimator
from coordar.metrics import evaluate_pose
from coordar.selection.fused_color import FUSED_COLOR_TERMS, fused_color_terms


def choices(terms: dict[str, np.ndarray]) -> dict[str, int]:
    """Index of the chosen hypothesis with all factors and with each one left out."""
    out = {"all factors": int(np.argmax(np.prod([terms[t] for t in FUSED_COLOR_TERMS], 0)))}
    for left_out in FUSED_COLOR_TERMS:
        kept = [terms[t] for t in FUSED_COLOR_TERMS if t != left_out]
        out[f"without {left_out}"] = int(np.argmax(np.prod(kept, axis=0)))
    return out


def main() -> int:
    args = study_parser(__doc__).parse_args()
    paths = case_paths(args)
    est = PoseEstimator.from_pretrained(args.checkpoint)
    hits: dict[tuple[int, str], list[bool]] = {}
    for p in tqdm(paths, desc="cases"):
        case = BenchCase.load(p)
        for k in sorted({1, args.refs}):
            refs = [case.single_reference] if k == 1 else list(case.references[:k])
            try:
                hypotheses = est.estimate(case.query, refs).hypotheses
            except EstimationError:
                hypotheses = []
            right = [evaluate_pose(h.T_cam_obj, case.T_cam_obj_gt, case.model_points,
                                   case.diameter_m, symmetric=case.symmetric).add_or_adds_m
                     < 0.1 * case.diameter_m for h in hypotheses]
            picked = choices(fused_color_terms(hypotheses, case.query, refs)) if right else {}
            for name in ["all factors"] + [f"without {t}" for t in FUSED_COLOR_TERMS]:
                hits.setdefault((k, name), []).append(bool(right) and right[picked[name]])
            hits.setdefault((k, "oracle"), []).append(any(right))
    print(f"{'selection':>26} {'refs':>4} {'ADD(-S)':>8}")
    for (k, name), rows in sorted(hits.items(), key=lambda x: x[0][0]):
        print(f"{name:>26} {k:4d} {100 * np.mean(rows):8.1f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
