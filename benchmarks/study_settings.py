"""Study: estimator settings side by side on cached benchmark cases (a development set).

Each ``--config`` is a comma-separated list of ``EstimatorConfig`` overrides; every config runs
``estimate()`` on the same cases with one reference (the case's single reference) and, with
``--refs K``, with all K references, the selector being the config's. Prints ADD(-S) recall at
0.1 d overall and per rotation bin, and the mean time per query::

    python benchmarks/study_settings.py bench_out/dev/cases/<hash> \\
        --config virtual_views=0 --config virtual_views=4,virtual_angle_deg=60 --refs 8
"""

from __future__ import annotations

import sys
import time

import numpy as np
from _study import case_paths, study_parser
from tqdm import tqdm

from coordar.bench.cases import BenchCase
from coordar.bench.report import ROTATION_BINS, rotation_bin
from coordar.errors import EstimationError
from coordar.estimator import EstimatorConfig, PoseEstimator
from coordar.metrics import evaluate_pose


def parse_config(text: str) -> dict:
    types = {f: type(getattr(EstimatorConfig(), f)) for f in EstimatorConfig.__dataclass_fields__}
    out = {}
    for item in filter(None, text.split(",")):
        key, value = item.split("=", 1)
        if types[key] is bool:
            out[key] = value.lower() in ("1", "true", "on", "yes")
        else:
            out[key] = types[key](value)
    return out


def main() -> int:
    parser = study_parser(__doc__)
    parser.add_argument("--config", action="append", type=parse_config, required=True)
    args = parser.parse_args()
    paths = case_paths(args)
    base = PoseEstimator.from_pretrained(args.checkpoint)
    bins = [b for b, _, _ in ROTATION_BINS]
    results = {}
    for p in tqdm(paths, desc="cases"):
        case = BenchCase.load(p)
        for ci, overrides in enumerate(args.config):
            est = base.with_config(**overrides)
            for k in sorted({1, args.refs}):
                refs = [case.single_reference] if k == 1 else list(case.references[:k])
                t0 = time.perf_counter()
                try:
                    T = est.estimate(case.query, refs).T_cam_obj
                except EstimationError:
                    T = None
                ms = (time.perf_counter() - t0) * 1e3
                err = evaluate_pose(T, case.T_cam_obj_gt, case.model_points, case.diameter_m,
                                    symmetric=case.symmetric).add_or_adds_m  # inf for a miss
                ok = err < 0.1 * case.diameter_m
                results.setdefault((ci, k), []).append((rotation_bin(case.rot_deg), ok, ms))
    print(f"{'config':>40} {'refs':>4} {'ADD(-S)':>8} " + " ".join(f"{b:>7}" for b in bins)
          + f" {'ms':>7}")
    for (ci, k), rows in sorted(results.items(), key=lambda x: (x[0][1], x[0][0])):
        name = ",".join(f"{a}={b}" for a, b in args.config[ci].items()) or "defaults"
        cells = " ".join(f"{100 * np.mean([ok for b2, ok, _ in rows if b2 == b]):7.1f}"
                         if any(b2 == b for b2, _, _ in rows) else f"{'-':>7}" for b in bins)
        print(f"{name:>40} {k:4d} {100 * np.mean([ok for _, ok, _ in rows]):8.1f} {cells} "
              f"{np.mean([ms for _, _, ms in rows]):7.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
