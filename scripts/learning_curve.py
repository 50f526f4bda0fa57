"""The estimator's learning curve: network-alone ADD(-S) on fixed development sets against
training hours, one point per snapshot of a training run.

    python scripts/learning_curve.py RUN --set train --set procedural:train --pairs 100 \
        --out bench_out/curve --png docs/images/learning_curve.png \
        --json docs/results/learning_curve.json --label "run 2"

``RUN`` is a ``coordar train estimator`` folder trained with ``--snapshot-minutes``; its
``snapshots/stepN.*`` are the points, and ``--start`` (the checkpoint the run was initialised
from, by default the shipped one) is hour 0, or ``--start-hours`` when the run continues
another run from that run's last checkpoint. Each point is one ``coordar bench --dev`` run of
the network alone (1 generation step, RANSAC, no ICP, no virtual views, one reference) under
``OUT/<set>/<point>/``; the points of a set share its rendered cases (``OUT/<set>/cases``), and
a point already benched is not run again, so re-running after more training evaluates only the
new snapshots.

The JSON holds one entry per run (``--label``, by default the run folder's name): re-running
replaces that run's entry and keeps the others, so a campaign whose runs started from
different checkpoints (a fresh machine starts again from the shipped one) keeps every run's
curve in one file and one plot. The plot draws each set in its colour and each run in its line
style.

Development sets only: the test split is never read here.
"""

from __future__ import annotations

import argparse
import json
import os
import sys
from pathlib import Path


def snapshots(run: Path) -> list[tuple[str, Path, float]]:
    """``(name, checkpoint, training hours)`` of a run's snapshots, by step."""
    out = []
    for js in sorted((run / "snapshots").glob("step*.json")):
        meta = json.loads(js.read_text())["meta"]
        out.append((js.stem, js.with_suffix(""), float(meta["elapsed_s"]) / 3600.0))
    return out


def curve_checkpoints(start: str, start_hours: float, points: list[tuple[str, Path, float]]
                      ) -> list[tuple[str, str, float]]:
    """``(name, checkpoint, hours)`` of every point: the starting checkpoint at
    ``start_hours``, then the run's snapshots (:func:`snapshots`) with their hours after it."""
    return [("start", start, start_hours)] + [(n, str(p), start_hours + h) for n, p, h in points]


def bench_args(objects: str, pairs: int, seed: int, out: Path, checkpoint: str) -> list[str]:
    """The ``coordar bench`` command line of one point: the network alone on one set."""
    return ["bench", "--objects", objects, "--dev", "--pairs", str(pairs), "--seed", str(seed),
            "--refs", "1", "--methods", "coordar", "--steps", "1", "--checkpoint", checkpoint,
            "--gallery", "0", "--out", str(out), "--resume"]


def point_dir(set_dir: Path, name: str) -> Path:
    """``set_dir/name``, whose ``cases`` is a link to the set's shared case cache."""
    out = set_dir / name
    out.mkdir(parents=True, exist_ok=True)
    (set_dir / "cases").mkdir(parents=True, exist_ok=True)
    link = out / "cases"
    if not link.exists():
        link.symlink_to(Path("..") / "cases")
    return out


def curve_point(results_json: Path, name: str, hours: float) -> dict:
    """``{name, hours, n, add_s_01d, by_rotation_bin}`` of the network-alone row of a bench."""
    rows = json.loads(results_json.read_text())["rows"]
    r = next(r for r in rows if r["method"] == "coordar" and r["refs"] == 1
             and r["selector"] == "single")
    return {"name": name, "hours": hours, "n": r["n"], "add_s_01d": r["add_s_01d"],
            "by_rotation_bin": {b: v["add_s_01d"] for b, v in r["by_rotation_bin"].items()}}


def merge_runs(old: dict | None, entry: dict, pairs: int, seed: int) -> dict:
    """The curve file with ``entry`` (``{label, start, curves}``) replacing its run's old entry.

    Raises ValueError when ``old`` was measured on other cases (pairs or seed): its points
    would not be comparable.
    """
    runs = []
    if old is not None:
        if (old["pairs"], old["seed"]) != (pairs, seed):
            raise ValueError(f"the curve file holds --pairs {old['pairs']} --seed {old['seed']}, "
                             f"not --pairs {pairs} --seed {seed}: write another --json")
        runs = [r for r in old["runs"] if r["label"] != entry["label"]]
    return {"pairs": pairs, "seed": seed, "runs": runs + [entry]}


def plot(curves: dict, path: Path) -> None:
    """Every run's curves: one colour per development set, one line style per run."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from matplotlib.lines import Line2D

    fig, ax = plt.subplots(figsize=(6.4, 4.0), dpi=110)
    sets = sorted({s for run in curves["runs"] for s in run["curves"]})
    styles = [("o", "-"), ("s", "--"), ("^", ":"), ("d", "-."), ("v", "-"), ("x", "--"),
              ("P", ":"), ("*", "-.")]
    for i, run in enumerate(curves["runs"]):
        marker, line = styles[i % len(styles)]
        for objects, pts in run["curves"].items():
            ax.plot([p["hours"] for p in pts], [p["add_s_01d"] for p in pts], marker=marker,
                    linestyle=line, color=f"C{sets.index(objects)}", markersize=4)
    ax.set_xlabel("fine-tuning hours on a 2-core CPU since the campaign's start")
    ax.set_ylabel("network alone: ADD(-S) @ 0.1 d (%)")
    ax.set_ylim(0, 100)
    ax.grid(True, alpha=0.3)
    # the line style names the run (below the axes: the labels are long), the colour the set
    runs = ax.legend([Line2D([], [], color="0.35", marker=m, linestyle=ls, markersize=4)
                      for m, ls in (styles[i % len(styles)] for i in range(len(curves["runs"])))],
                     [run["label"] for run in curves["runs"]], title="run", fontsize=7,
                     title_fontsize=7, loc="upper left", bbox_to_anchor=(0.0, -0.14))
    ax.add_artist(runs)
    ax.legend([Line2D([], [], color=f"C{j}", linewidth=2) for j in range(len(sets))], sets,
              title="development set (train-split objects)", fontsize=7, title_fontsize=7,
              loc="lower right")
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, bbox_inches="tight", bbox_extra_artists=[runs])
    plt.close(fig)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("run", type=Path, help="training run folder with snapshots/")
    p.add_argument("--set", dest="sets", action="append", default=[],
                   help="development object set (repeatable; default: train)")
    p.add_argument("--pairs", type=int, default=100, help="cases per set")
    p.add_argument("--seed", type=int, default=11, help="seed of the cases")
    p.add_argument("--start", default="coordar/checkpoints/coordar_small",
                   help="the checkpoint the run started from (hour 0)")
    p.add_argument("--start-hours", type=float, default=0.0,
                   help="training hours behind --start when it is another run's checkpoint "
                        "(the run continues that one): added to every point")
    p.add_argument("--out", type=Path, default=Path("bench_out/curve"))
    p.add_argument("--png", type=Path, default=Path("docs/images/learning_curve.png"))
    p.add_argument("--json", type=Path, default=Path("docs/results/learning_curve.json"))
    p.add_argument("--label", help="the run's name in the JSON and the plot (default: RUN's name)")
    args = p.parse_args(argv)
    from coordar_cli.main import main as coordar_main

    points = snapshots(args.run)
    if not points:
        print(f"error: {args.run}/snapshots holds no snapshots (train with --snapshot-minutes)",
              file=sys.stderr)
        return 2
    curves = {}
    for objects in args.sets or ["train"]:
        set_dir = args.out / objects.replace(":", "_")
        pts = []
        for name, checkpoint, hours in curve_checkpoints(args.start, args.start_hours, points):
            out = point_dir(set_dir, name)
            if not (out / "results.json").exists():
                rc = coordar_main(bench_args(objects, args.pairs, args.seed, out, checkpoint))
                if rc != 0:
                    return rc
            pts.append(curve_point(out / "results.json", name, hours))
        curves[objects] = pts
    old = json.loads(args.json.read_text()) if args.json.exists() else None
    entry = {"label": args.label or args.run.name, "start": args.start, "curves": curves}
    try:
        merged = merge_runs(old, entry, args.pairs, args.seed)
    except ValueError as e:
        print(f"error: {e}", file=sys.stderr)
        return 2
    plot(merged, args.png)
    args.json.parent.mkdir(parents=True, exist_ok=True)
    tmp = args.json.with_name(f".{args.json.name}.tmp")
    tmp.write_text(json.dumps(merged, indent=2))
    os.replace(tmp, args.json)
    for objects, pts in curves.items():
        print(objects + ": " + ", ".join(f"{p['hours']:.2f} h {p['add_s_01d']:.1f}" for p in pts))
    return 0


if __name__ == "__main__":
    sys.exit(main())
