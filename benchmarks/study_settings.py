"""Estimator settings side by side on cached benchmark cases: how to choose an inference
setting on a development set without touching the test split.

Each ``--config`` is a comma-separated list of ``EstimatorConfig`` overrides (a field of its
``selection``, the :class:`~coordar.selection.config.SelectionConfig`, as
``selection.NAME=VALUE``); every config runs ``estimate()`` on the same cases with one
reference (the case's single reference) or, with ``--refs 8`` (or ``--refs 1,8``), with the
case's first 8 references, the selector being the config's. Prints ADD(-S) recall at 0.1 d
overall and per rotation bin, the cases each config wins and loses against the first, and the
mean and median time per query. The cases are those a ``coordar bench`` run cached
(``OUT/cases/<hash>/case_*.npz``), on the training objects with ``--dev``; several folders
(``NAME=FOLDER``) each get their rows::

    coordar bench --objects train --dev --pairs 60 --refs 8 --seed 1 --methods o3d \\
        --out bench_out/dev
    python benchmarks/study_settings.py bench_out/dev/cases/<hash> \\
        --config "" --config virtual_views=0 --config virtual_views=4,virtual_angle_deg=60 \\
        --config selection.fit_tol_single_d=0.05 --refs 1,8

``--json FILE`` also writes the rows as a ``"kind": "table"`` file of ``docs/results/``
(``scripts/results_tables.py`` renders it; give it a ``title`` and a ``note`` there), and with
``--append`` adds them to the rows and commands it has.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import sys
import time
from dataclasses import replace

import numpy as np
import torch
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


def settings_table(results: dict, labels: list[str]) -> tuple[list[str], list[list[str]]]:
    """Columns and rows of the study: ``results[(set, config index, refs)]`` a list of
    ``(rotation bin, right, ms)`` per case, in the same case order for every config of a set;
    ``labels`` the configs' names. Won / lost counts each config's cases against config 0's."""
    bins = [b for b, _, _ in ROTATION_BINS]
    columns = ["set", "settings", "refs", "cases", "ADD(-S)", "won / lost", *bins,
               "ms mean", "ms median"]
    rows = []
    order = {name: i for i, name in enumerate(dict.fromkeys(key[0] for key in results))}
    for (name, ci, k), cases in sorted(results.items(),
                                       key=lambda x: (order[x[0][0]], x[0][2], x[0][1])):
        right = np.array([ok for _, ok, _ in cases])
        first = np.array([ok for _, ok, _ in results[(name, 0, k)]])
        ms = [m for _, _, m in cases]
        cells = [f"{100 * np.mean([ok for b2, ok, _ in cases if b2 == b]):.0f}"
                 if any(b2 == b for b2, _, _ in cases) else "-" for b in bins]
        rows.append([name, labels[ci], str(k), str(len(cases)), f"{100 * right.mean():.1f}",
                     "-" if ci == 0 else f"{int((right & ~first).sum())} / "
                                         f"{int((first & ~right).sum())}",
                     *cells, f"{np.mean(ms):.0f}", f"{np.median(ms):.0f}"])
    return columns, rows


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("cases", nargs="+",
                        help="folders of bench case_*.npz files (development sets), each "
                             "FOLDER or NAME=FOLDER")
    parser.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    parser.add_argument("--limit", type=int, default=0, help="first N cases only")
    parser.add_argument("--refs", default="1",
                        help="comma-separated reference counts to run each config with "
                             "(default 1: the case's single reference; K: its first K)")
    parser.add_argument("--config", action="append", required=True,
                        help="EstimatorConfig overrides, e.g. virtual_views=0,steps=4, or "
                             "LABEL:OVERRIDES (repeatable: one row each; \"\" the defaults)")
    parser.add_argument("--threads", type=int, default=1, help="torch threads (default 1)")
    parser.add_argument("--json", default=None, help="also write the rows to this table file")
    parser.add_argument("--append", action="store_true",
                        help="with --json: add the rows (and the command) to those the file has")
    args = parser.parse_args()
    try:
        counts = sorted({int(k) for k in args.refs.split(",")})
    except ValueError:
        parser.error(f"--refs: expected comma-separated integers, got {args.refs!r}")
    if counts[0] < 1:
        parser.error(f"--refs: expected counts >= 1, got {args.refs!r}")
    labels, texts = [], []
    for text in args.config:
        label, _, overrides = text.rpartition(":")
        labels.append(label or overrides or "defaults")
        texts.append(overrides)
    try:
        configs = [parse_config(text) for text in texts]
    except (argparse.ArgumentTypeError, ValueError) as exc:
        parser.error(f"--config: {exc}")
    sets = [(c.split("=", 1) if "=" in c else (c, c)) for c in args.cases]
    paths = {name: sorted(glob.glob(os.path.join(folder, "case_*.npz")))[:args.limit or None]
             for name, folder in sets}
    for name, found in paths.items():
        if not found:
            print(f"error: no case_*.npz in {dict(sets)[name]}", file=sys.stderr)
            return 2
    torch.set_num_threads(args.threads)
    base = PoseEstimator.from_pretrained(args.checkpoint)
    results = {}
    for name, found in paths.items():
        for p in tqdm(found, desc=name):
            case = BenchCase.load(p)
            for ci, overrides in enumerate(configs):
                est = base.with_config(**overrides)
                for k in counts:
                    refs = [case.single_reference] if k == 1 else list(case.references[:k])
                    t0 = time.perf_counter()
                    try:
                        T = est.estimate(case.query, refs).T_cam_obj
                    except EstimationError:
                        T = None
                    ms = (time.perf_counter() - t0) * 1e3
                    err = evaluate_pose(T, case.T_cam_obj_gt, case.model_points,
                                        case.diameter_m, symmetric=case.symmetric).add_or_adds_m
                    ok = bool(err < 0.1 * case.diameter_m)  # inf for a miss
                    results.setdefault((name, ci, k), []).append(
                        (rotation_bin(case.rot_deg), ok, ms))
    columns, rows = settings_table(results, labels)
    widths = [max(len(str(x)) for x in col) for col in zip(columns, *rows)]
    for row in [columns, *rows]:
        print("  ".join(str(x).rjust(w) for x, w in zip(row, widths)))
    if args.json:
        command = " ".join(["python benchmarks/study_settings.py"]
                           + [repr(a) if not a or " " in a else a for a in sys.argv[1:]])
        table = {"kind": "table", "title": "", "note": "", "command": [command],
                 "columns": columns, "rows": rows}
        if args.append and os.path.exists(args.json):
            with open(args.json) as f:
                old = json.load(f)
            if old.get("columns") != columns:
                print(f"error: {args.json} has other columns", file=sys.stderr)
                return 2
            before = old["command"] if isinstance(old["command"], list) else [old["command"]]
            table = {**old, "command": before + [command], "rows": old["rows"] + rows}
        with open(args.json, "w") as f:
            json.dump(table, f, indent=1, ensure_ascii=False)
            f.write("\n")
        print(f"wrote: {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
