"""The paper's ablation table on our data: the network alone of each ablation arm, side by side.

Each arm is a ``coordar train estimator`` run of ``scripts/train_all.sh`` ``STAGES=ablation``
(``RUNS/ablation/<arm>``: the same data, budget and tokenizer, from scratch). Every arm is benched
on the same cases as the network alone (one reference, RANSAC, no ICP, no virtual views, no
flips; ``coordar bench --methods coordar``), the token arms at 1 and 4 generation steps, and the
rows go to a ``"kind": "table"`` file for ``scripts/results_tables.py``::

    python benchmarks/bench_ablation.py --runs ~/coordar-runs/ablation --objects test \\
        --pairs 100 --seed 0 --out bench_out/ablation --json docs/results/11_ablation.json

A checkpoint already benched is not benched again (``--resume``, one folder per arm and training
step), so adding an arm later benches that arm alone. On the test split an arm short of its step
budget is not benched (its ``model`` is a mid-training checkpoint); ``--dev`` benches any
checkpoint, to compare the arms while they train. An arm without a ``model`` keeps its row from
the table file when that file was made on the same cases (the arms can train on different
machines, one after another); else it is left out with a message.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path

#: (arm folder, row name, what differs from the shipped design), in table order
ARMS = (
    ("tokens", "masked AR over tokens (the shipped design)", "-"),
    ("parallel", "tokens predicted in parallel", "every token masked in training"),
    ("regression", "without tokenization", "a regression head for the ROC map"),
    ("rgb-only", "RGB-only query", "no query-geometry encoder"),
)

COLUMNS = ["arm", "differs by", "training steps", "minutes", "ADD(-S), 1 step", "AR",
           "ADD 0-30°", "30-60°", "60-90°", "90-180°", "ADD(-S), 4 steps"]


def bench_args(objects: str, pairs: int, seed: int, checkpoint: str, steps: str, out: Path,
               dev: bool = False) -> list[str]:
    """The ``coordar bench`` command line of one arm (``dev``: a development set)."""
    return ["bench", "--objects", objects, *(["--dev"] if dev else []), "--pairs", str(pairs),
            "--seed", str(seed),
            "--refs", "1", "--methods", "coordar", "--steps", steps, "--checkpoint", checkpoint,
            "--gallery", "0", "--out", str(out), "--resume"]


def network_row(results: dict, steps: int) -> dict | None:
    """The single-reference network-alone row of a bench's ``results.json`` at ``steps``."""
    return next((r for r in results["rows"] if r["method"] == "coordar" and r["refs"] == 1
                 and r["selector"] == "single" and r["steps"] == steps), None)


def arm_row(name: str, differs: str, results: dict, meta: dict) -> list[str]:
    """One table row from an arm's bench results and its checkpoint's ``meta``
    (``{"step", "elapsed_s"}``, as ``coordar train`` writes it)."""
    one, four = network_row(results, 1), network_row(results, 4)
    bins = one["by_rotation_bin"]
    return [name, differs, str(meta["step"]), f"{meta['elapsed_s'] / 60:.0f}",
            f"{one['add_s_01d']:.1f}", f"{one['ar']:.1f}",
            *(f"{bins[b]['add_01d']:.0f}" for b in ("0-30", "30-60", "60-90", "90-180")),
            f"{four['add_s_01d']:.1f}" if four is not None else "-"]


def table(rows: list[list[str]], command: str, objects: str, pairs: int, seed: int) -> dict:
    return {"kind": "table", "title": "Ablations of the network",
            "command": command,
            "note": (f"The network alone (one reference, 1 or 4 generation steps, RANSAC, no ICP, "
                     f"no virtual views, no flips) on the same {pairs} cases "
                     f"(`--objects {objects} --seed {seed}`), each arm trained from scratch "
                     "around the shipped tokenizer on the same pairs for the same number of steps "
                     "(`scripts/train_all.sh`, `STAGES=ablation`). ADD(-S) and AR in percent; "
                     "the rotation bins are ADD."),
            "columns": COLUMNS, "rows": rows}


def kept_rows(path: Path, command: str) -> dict[str, list[str]]:
    """The rows of an earlier table file at ``path`` by arm name, when it was made by the same
    ``command`` (same objects, pairs, seed and development flag); else none."""
    if not path.exists():
        return {}
    old = json.loads(path.read_text())
    return {r[0]: r for r in old.get("rows", [])} if old.get("command") == command else {}


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--runs", type=Path, required=True, help="the RUNS/ablation folder")
    p.add_argument("--objects", default="test")
    p.add_argument("--dev", action="store_true",
                   help="a development set of the object source (to compare arms while they train)")
    p.add_argument("--pairs", type=int, default=100)
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--out", type=Path, default=Path("bench_out/ablation"))
    p.add_argument("--json", type=Path, default=Path("docs/results/11_ablation.json"))
    args = p.parse_args(argv)
    from coordar.checkpoint import load_checkpoint_config
    from coordar_cli.main import main as coordar_main

    command = ("python benchmarks/bench_ablation.py --runs RUNS/ablation "
               f"--objects {args.objects}{' --dev' if args.dev else ''} --pairs {args.pairs} "
               f"--seed {args.seed}")
    kept = kept_rows(args.json, command)
    rows = []
    cases = args.out / "cases"
    cases.mkdir(parents=True, exist_ok=True)
    for arm, name, differs in ARMS:
        model = args.runs / arm / "model"
        if not model.with_suffix(".json").exists():
            if name in kept:
                print(f"{arm}: no trained model at {model}, its row kept from {args.json}")
                rows.append(kept[name])
            else:
                print(f"{arm}: no trained model at {model}, left out")
            continue
        header = load_checkpoint_config(model)
        run_config = json.loads((args.runs / arm / "config.json").read_text())
        budget = run_config["train"]["loop"]["max_steps"]
        step = header["meta"]["step"]
        if step < budget and not args.dev:  # the test split is read at the budget only
            print(f"{arm}: still training ({step} of {budget} steps)"
                  + (f", its row kept from {args.json}" if name in kept else ", left out"))
            if name in kept:
                rows.append(kept[name])
            continue
        steps = "1" if header["config"]["model"]["head"] == "regression" else "1,4"
        out = args.out / arm / f"step{step}"  # a checkpoint benched once, at its own step
        out.mkdir(parents=True, exist_ok=True)
        if not (out / "cases").exists():
            (out / "cases").symlink_to(Path("../..") / "cases")  # every arm on the same cases
        if not (out / "results.json").exists():
            rc = coordar_main(bench_args(args.objects, args.pairs, args.seed, str(model), steps,
                                         out, args.dev))
            if rc != 0:
                return rc
        rows.append(arm_row(name, differs, json.loads((out / "results.json").read_text()),
                            header["meta"]))
    if not rows:
        print(f"error: no trained arm under {args.runs}", file=sys.stderr)
        return 2
    args.json.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.json.with_name(f".{args.json.name}.tmp")
    tmp.write_text(json.dumps(table(rows, command, args.objects, args.pairs, args.seed),
                              indent=1))
    os.replace(tmp, args.json)
    for r in rows:
        print(" | ".join(r))
    return 0


if __name__ == "__main__":
    sys.exit(main())
