"""Estimator settings side by side on cached benchmark cases: how to choose an inference
setting on a development set without touching the test split.

Each ``--config`` is a comma-separated list of ``EstimatorConfig`` overrides (a field of its
``selection``, the :class:`~coordar.selection.config.SelectionConfig`, as
``selection.NAME=VALUE``); every config runs ``estimate()`` on the same cases with one
reference (the case's single reference) and, with ``--refs K``, with the case's first K
references, the selector being the config's. Prints ADD(-S) recall at 0.1 d overall and per
rotation bin, and the mean time per query. The cases are those a ``coordar bench`` run cached
(``OUT/cases/<hash>/case_*.npz``), on the training objects with ``--dev``::

    coordar bench --objects train --dev --pairs 60 --refs 8 --seed 1 --methods o3d \\
        --out bench_out/dev
    python benchmarks/study_settings.py bench_out/dev/cases/<hash> \\
        --config virtual_views=0 --config virtual_views=4,virtual_angle_deg=60 \\
        --config selection.fit_tol_single_d=0.05 --refs 8
"""

from __future__ import annotations

import argparse
import glob
import os
import sys
import time
from dataclasses import replace

import numpy as np
from tqdm import tqdm

from coordar.bench.cases import BenchCase
from coordar.bench.report import ROTATION_BINS, rotation_bin
from coordar.errors import EstimationError
from coordar.estimator import EstimatorConfig, PoseEstimator
from coordar.metrics import evaluate_pose


def _typed(config, key: str, value: str):
    kind = type(getattr(config, key))
    return value.lower() in ("1", "true", "on", "yes") if kind is bool else kind(value)


def parse_config(text: str) -> dict:
    """``"a=1,selection.b=2"`` -> ``EstimatorConfig`` overrides (``selection`` a whole
    ``SelectionConfig``: the defaults but for the fields named)."""
    base = EstimatorConfig()
    out, selection = {}, {}
    for item in filter(None, text.split(",")):
        key, value = item.split("=", 1)
        if key.startswith("selection."):
            key = key.split(".", 1)[1]
            if key not in base.selection.__dataclass_fields__:
                raise argparse.ArgumentTypeError(f"unknown SelectionConfig field {key!r}")
            selection[key] = _typed(base.selection, key, value)
        elif key in EstimatorConfig.__dataclass_fields__:
            out[key] = _typed(base, key, value)
        else:
            raise argparse.ArgumentTypeError(f"unknown EstimatorConfig field {key!r}")
    if selection:
        out["selection"] = replace(base.selection, **selection)
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("cases", help="folder of bench case_*.npz files (a development set)")
    parser.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    parser.add_argument("--limit", type=int, default=0, help="first N cases only")
    parser.add_argument("--refs", type=int, default=1, help="also run with this many references")
    parser.add_argument("--config", action="append", required=True,
                        help="EstimatorConfig overrides, e.g. virtual_views=0,steps=4 "
                             "(repeatable: one row each)")
    args = parser.parse_args()
    try:
        configs = [parse_config(text) for text in args.config]
    except (argparse.ArgumentTypeError, ValueError) as exc:
        parser.error(f"--config: {exc}")
    paths = sorted(glob.glob(os.path.join(args.cases, "case_*.npz")))[:args.limit or None]
    if not paths:
        print(f"error: no case_*.npz in {args.cases}", file=sys.stderr)
        return 2
    base = PoseEstimator.from_pretrained(args.checkpoint)
    bins = [b for b, _, _ in ROTATION_BINS]
    results = {}
    for p in tqdm(paths, desc="cases"):
        case = BenchCase.load(p)
        for ci, overrides in enumerate(configs):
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
        name = args.config[ci] or "defaults"
        cells = " ".join(f"{100 * np.mean([ok for b2, ok, _ in rows if b2 == b]):7.1f}"
                         if any(b2 == b for b2, _, _ in rows) else f"{'-':>7}" for b in bins)
        print(f"{name:>40} {k:4d} {100 * np.mean([ok for _, ok, _ in rows]):8.1f} {cells} "
              f"{np.mean([ms for _, _, ms in rows]):7.0f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
