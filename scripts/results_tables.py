"""Render the documentation's results tables from benchmark JSON.

    .venv/bin/python scripts/results_tables.py            # docs/results.md and the README block
    .venv/bin/python scripts/results_tables.py --check    # exit 1 if either is out of date

After a fresh ``coordar bench --out bench_out/main``, copy its ``results.json`` over
``docs/results/01_test_seed0.json`` (keeping the config's ``title``, ``command`` and ``note``)
and run the script again. The grasping trials' table is made from ``graspkit trials`` runs::

    .venv/bin/python scripts/results_tables.py --trials-from out/trials_*/results.json

writes ``docs/results/04_pick_and_place.json`` (``--trials-out``) from their rows and commands
(one row per task and pose source; the runs must share objects, trials, seed and references),
then renders the pages as usual; a block between ``<!-- trials:begin -->`` and
``<!-- trials:end -->`` in a Markdown file gets the success rates from that table.
``--sensitivity-from OUT/sensitivity.json`` (a ``graspkit sensitivity`` run) writes
``docs/results/09_sensitivity.json`` the same way, and its figure ``docs/images/sensitivity.png``. A block
``<!-- table NN_name.json | column | column -->`` ... ``<!-- table end -->`` in those Markdown
files gets the named columns of that table file.

Inputs (default ``docs/results/NN_*.json``, the numbered files, in name order: one section of the
page each): ``results.json`` files as ``coordar bench`` writes them, or subsets of that schema
(see ``coordar/bench/tables.py``). Outputs:
``docs/results.md`` (a section per file) and the summary table between the lines
``<!-- results:begin -->`` and ``<!-- results:end -->`` of README.md and docs/model_card.md,
from the ``--summary`` file.
"""

from __future__ import annotations

import argparse
import glob
import json
import os
import re
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from coordar.checkpoint import weights_sha256  # noqa: E402
from coordar.bench.tables import (  # noqa: E402
    load_results, plain_table, replace_block, results_markdown, summary_table,
)

PREAMBLE = """\
Every figure of this page was measured with the shipped checkpoint
(`coordar/checkpoints/coordar_small`) on a 2-core CPU, or, where its section says so, with an
earlier one of the same architecture; each section names the command that produced it, each
benchmark section the SHA-256 of the weights it measured, and each row or note the commit of
the code it ran. `scripts/measure_all.sh` (`make bench`) re-runs them all.

The benchmark's cases: held-out objects (the test split, never seen in training), cluttered
tabletop scenes, occluders in 30 % of the queries, the depth-sensor noise model on, 640x480
queries, the relative rotation to the single reference spread evenly over 0-180 degrees (a
quarter of the cases in each bin). Scores in percent: ADD(-S) and ADD-S recall at 0.1 x the
object diameter (ADD(-S) uses ADD-S for objects flagged symmetric), the AUC of ADD over 0-10 cm,
AR the BOP19 average recall (mean of VSD, MSSD and MSPD; no symmetry transforms, so AR is strict
for symmetric objects). ADD by rotation bin is ADD, not ADD(-S). ms/query is the wall time of
the estimate on that machine, one run (runs move by up to a third). `-`: not measured.

The first table's rows are one bench run: the network alone, then the estimator's presets
(`fast`: the network, the robust fit and the gated ICP; `default`; `thorough`: the widest
search), beside Open3D registration. `oracle` picks the best hypothesis with the ground truth: a
ceiling, not a selector. When to look again before acting on an estimate is
`coordar.LookAgainPolicy.calibrated(k)`, calibrated on development sets (docs/architecture.md)."""


TRIALS_JSON = os.path.join(ROOT, "docs", "results", "04_pick_and_place.json")
#: Pose sources in table order, and their names there ({refs}: the reference views).
TRIAL_SOURCES = {"gt": "ground truth", "coordar": "CoordAR ({refs} references, default preset)",
                 "o3d": "Open3D FPFH + RANSAC + ICP"}
TRIAL_TASKS = ("pick", "reorient")
#: Run settings that every run of one table must share.
TRIAL_SHARED = ("objects", "trials", "seed", "refs", "references", "look_mode", "distractors",
                "no_depth_noise")


def _look_mode(config: dict) -> str:
    """A run's ``--look-again`` (``off``, ``on``, ``fuse``; older runs record a boolean)."""
    return config.get("look_mode") or ("on" if config.get("look_again") else "off")


TRIALS_BEGIN, TRIALS_END = "<!-- trials:begin -->", "<!-- trials:end -->"


def trials_summary(table: dict) -> str:
    """The README's grasping block: success % per task (rows) and pose source (columns), from
    the table :func:`trials_table` made."""
    sources = list(dict.fromkeys(row[1] for row in table["rows"]))
    tasks = list(dict.fromkeys(row[0] for row in table["rows"]))
    cells = {(row[0], row[1]): row[3] for row in table["rows"]}
    trials = sorted({row[2] for row in table["rows"]})
    lines = ["| task (success %) | " + " | ".join(sources) + " |",
             "|---" + "|---:" * len(sources) + "|"]
    for task in tasks:
        lines.append(f"| `{task}` | " + " | ".join(cells.get((task, s), "-") for s in sources)
                     + " |")
    return "\n".join(lines + ["", f"{' / '.join(trials)} trials per task and pose source; "
                               "the failure reasons and pose errors are in "
                               "[docs/results.md](docs/results.md#grasping-trials-pick-and-reorient)."])


def _fmt(x, digits: int = 1, unit: str = "") -> str:
    return "-" if x is None else f"{x:.{digits}f}{unit}"


def trials_table(runs: list[dict]) -> dict:
    """The ``"kind": "table"`` file of grasping trials from ``graspkit trials`` results.

    Args:
        runs: ``results.json`` dicts (``{"config": {...}, "rows": [...]}``) of one or more
            runs, e.g. one per task and pose source; their configs must agree on
            :data:`TRIAL_SHARED` and name their ``command``.

    Returns:
        ``{"kind": "table", "title", "command": [one per run], "note", "columns", "rows"}``:
        a row per task (pick, then reorient) and pose source (gt, coordar, o3d, then others).

    Raises:
        ValueError: no runs, a run without rows or command, runs that disagree on a shared
            setting, or one task and source measured twice.
    """
    if not runs:
        raise ValueError("runs: give at least one graspkit trials results.json")
    shared = {}
    for i, run in enumerate(runs):
        config = run.get("config") or {}
        if not run.get("rows") or not config.get("command"):
            raise ValueError(f"runs[{i}]: expected 'rows' and a 'command' in its 'config' "
                             "(graspkit trials results.json)")
        for key in TRIAL_SHARED:
            value = _look_mode(config) if key == "look_mode" else config.get(key)
            if key in shared and value != shared[key]:
                raise ValueError(f"runs[{i}]: {key} = {value!r}, the other runs "
                                 f"{shared[key]!r}: one table holds runs of one setting")
            shared.setdefault(key, value)
    found = {}
    for i, run in enumerate(runs):
        for row in run["rows"]:
            key = (row["task"], row["pose_source"])
            if key in found:
                raise ValueError(f"runs[{i}]: task {key[0]!r} and source {key[1]!r} measured "
                                 "twice")
            found[key] = (row, run["config"].get("commit"))
    order = list(TRIAL_SOURCES) + sorted({s for _, s in found} - set(TRIAL_SOURCES))
    keys = sorted(found, key=lambda k: (TRIAL_TASKS.index(k[0]) if k[0] in TRIAL_TASKS
                                        else len(TRIAL_TASKS), k[0], order.index(k[1])))
    rows = []
    for task, source in keys:
        r, _ = found[(task, source)]
        reasons = ", ".join(f"{k} {v}" for k, v in sorted(r["failure_reasons"].items()))
        gave_up = ", ".join(f"{k} {v}" for k, v in sorted(r.get("gave_up_reasons", {}).items()))
        final = ("-" if r.get("median_final_pos_err_cm") is None else
                 f"{10 * r['median_final_pos_err_cm']:.1f} mm, "
                 f"{r['median_final_rot_err_deg']:.1f}°")
        rows.append([task, TRIAL_SOURCES.get(source, source).format(refs=shared["refs"]),
                     str(r["trials"]), _fmt(r["success_rate"]), _fmt(r["pick_rate"]),
                     reasons + (f"; gave up: {gave_up}" if gave_up else "") or "none",
                     _fmt(r["mean_rot_err_deg"], 0, "°"), _fmt(r["mean_trans_err_mm"], 1, " mm"),
                     final, _fmt(r["s_per_trial"], 2)])
    commits = sorted({c or "unknown" for _, c in found.values()})
    note = (
        f"A Franka Panda in PyBullet, Pinocchio IK, model-free antipodal grasps from "
        f"{shared['refs']} reference views of the registration station, a cluttered table, "
        f"depth noise {'off' if shared['no_depth_noise'] else 'on'}, look again "
        f"{shared['look_mode']}; {shared['trials']} trials per task and "
        f"pose source on the `{shared['objects']}` objects, seed {shared['seed']} (every source "
        "and both tasks see the same scenes). `pick` succeeds when the object is put down "
        "within 3 cm of a spot, in any orientation, so it barely tests the pose; `reorient` "
        "when the object's final true pose is within 1.5 cm and 15° of a target (the spot and "
        "a yaw drawn per trial, the same face up), placed from the estimated pose, so an "
        "orientation error fails it. Estimate errors are means over the trials that produced "
        "a pose; the final-pose error is the median over the trials whose object was put "
        f"down. Measured at commit{'s' if len(commits) > 1 else ''} {', '.join(commits)}; "
        "s/trial is the wall time on a "
        "2-core machine shared with other jobs.")
    return {"kind": "table", "title": "Grasping trials: pick and reorient",
            "command": [run["config"]["command"] for run in runs], "note": note,
            "columns": ["task", "pose source", "trials", "success %", "pick %",
                        "failures", "mean rot. err", "mean trans. err",
                        "final pose err (median)", "s/trial"],
            "rows": rows}


SENSITIVITY_JSON = os.path.join(ROOT, "docs", "results", "09_sensitivity.json")
SENSITIVITY_PNG = os.path.join(ROOT, "docs", "images", "sensitivity.png")

#: A block of chosen columns of one ``"kind": "table"`` file: the line
#: ``<!-- table 08_onboarding.json | references | ADD(-S) | AR -->``, the table, then
#: ``<!-- table end -->`` (file names are in docs/results/, columns by their names).
TABLE_BLOCK = re.compile(r"^<!-- table (\S+) \| (.+?) -->\n.*?^<!-- table end -->$",
                         re.MULTILINE | re.DOTALL)


def column_blocks(text: str, tables: dict[str, dict]) -> str:
    """``text`` with every :data:`TABLE_BLOCK` rendered from ``tables`` (file name -> table).

    Raises:
        ValueError: a block naming a file that is not a table, or a column it lacks.
    """
    def render(match: re.Match) -> str:
        name, wanted = match.group(1), [c.strip() for c in match.group(2).split("|")]
        table = tables.get(name)
        if table is None or table.get("kind") != "table":
            raise ValueError(f"table block: {name!r} is not a 'kind: table' file of "
                             "docs/results/")
        missing = [c for c in wanted if c not in table["columns"]]
        if missing:
            raise ValueError(f"table block: {name} has no columns {missing} "
                             f"(it has {table['columns']})")
        cols = [table["columns"].index(c) for c in wanted]
        body = plain_table({"columns": wanted,
                            "rows": [[row[i] for i in cols] for row in table["rows"]]})
        return f"{match.group(0).split(chr(10))[0]}\n{body}<!-- table end -->"

    return TABLE_BLOCK.sub(render, text)


def sensitivity_table(run: dict) -> dict:
    """The ``"kind": "table"`` file of a ``graspkit sensitivity`` run.

    Args:
        run: its ``sensitivity.json`` (``{"config": {...}, "rows": [...]}``, a row per task and
            error bin), whose config names its ``command``.

    Returns:
        ``{"kind": "table", "title", "command", "note", "columns", "rows"}``: a row per task,
        success % per injected rotation (degrees), then per injected translation (mm).

    Raises:
        ValueError: a run without rows or command.
    """
    config = run.get("config") or {}
    if not run.get("rows") or not config.get("command"):
        raise ValueError("run: expected 'rows' and a 'command' in its 'config' "
                         "(graspkit sensitivity sensitivity.json)")
    bins = []  # (sweep, size) in the run's order: the rotation sweep (0 included) first
    for r in run["rows"]:
        b = ("rotation", r["rotation_deg"]) if r["sweep"] == "rotation" else \
            ("translation", r["translation_mm"])
        if b not in bins:
            bins.append(b)
    tasks = list(dict.fromkeys(r["task"] for r in run["rows"]))
    cells = {(r["task"], ("rotation", r["rotation_deg"]) if r["sweep"] == "rotation"
              else ("translation", r["translation_mm"])): r["success_rate"] for r in run["rows"]}
    rows = [[task] + [_fmt(cells.get((task, b)), 0) for b in bins] for task in tasks]
    columns = ["task"] + [f"{v:g}°" if sweep == "rotation" else f"{v:g} mm"
                          for sweep, v in bins]
    errors = config.get("source_median_errors") or {}
    names = {"coordar": "CoordAR", "o3d": "Open3D", "gt": "ground truth"}
    seen = "; ".join(f"{names.get(k, k)} {v[0]:.1f}°, {v[1]:.1f} mm"
                     for k, v in sorted(errors.items()))
    note = (
        f"Success % of each task with the ground-truth pose turned by exactly the column's "
        f"angle about a random axis (through the object's centre), or moved by exactly its "
        f"distance in a random direction; {config['trials_per_bin']} trials per bin and task on "
        f"the `{config['objects']}` objects, seed {config['seed']}, {config['refs']} reference "
        "views; trial i of every bin sees the same scene and target. "
        + (f"Median estimate errors of the pose sources in the `graspkit trials` runs given "
              f"with `--errors`: {seen}. "
           if seen else "")
        + f"Measured at commit {config.get('commit') or 'unknown'}; the plot, with the "
        "distribution of the sources' errors, is docs/images/sensitivity.png.")
    return {"kind": "table", "title": "How accurate must a pose be? Success against injected "
            "pose error", "command": [config["command"]], "note": note, "columns": columns,
            "rows": rows}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("files", nargs="*",
                        help="results JSON files (default docs/results/NN_*.json)")
    parser.add_argument("--summary", default=None,
                        help="the file of the summary table (default: the first input)")
    parser.add_argument("--out", default=os.path.join(ROOT, "docs", "results.md"))
    parser.add_argument("--blocks", nargs="*",
                        default=[os.path.join(ROOT, "README.md"),
                                 os.path.join(ROOT, "docs", "model_card.md")],
                        help="Markdown files whose results block gets the summary table")
    parser.add_argument("--check", action="store_true",
                        help="write nothing; exit 1 if an output differs from its rendering")
    parser.add_argument("--trials-from", nargs="+", default=None, metavar="RESULTS_JSON",
                        help="graspkit trials results.json files: (re)make the trials table "
                             "from them first")
    parser.add_argument("--trials-out", default=TRIALS_JSON,
                        help="where the trials table goes (default docs/results/"
                             "04_pick_and_place.json)")
    parser.add_argument("--sensitivity-from", default=None, metavar="SENSITIVITY_JSON",
                        help="a graspkit sensitivity sensitivity.json: (re)make its table "
                             "(docs/results/09_sensitivity.json) from it first")
    args = parser.parse_args(argv)

    stale = []
    if args.sensitivity_from:
        with open(args.sensitivity_from) as f:
            try:
                text = json.dumps(sensitivity_table(json.load(f)), indent=1,
                                  ensure_ascii=False) + "\n"
            except ValueError as err:
                print(f"error: {err}", file=sys.stderr)
                return 2
        old = open(SENSITIVITY_JSON).read() if os.path.exists(SENSITIVITY_JSON) else None
        if old != text:
            stale.append(SENSITIVITY_JSON)
            if not args.check:
                with open(SENSITIVITY_JSON, "w") as f:
                    f.write(text)
        if not args.check:  # the figure from the same run (and the errors it was given)
            from graspkit.sensitivity import plot_sensitivity

            with open(args.sensitivity_from) as f:
                run = json.load(f)
            errors = {k: (v["rot_deg"], v["trans_mm"])
                      for k, v in (run["config"].get("source_errors") or {}).items()}
            plot_sensitivity(run, SENSITIVITY_PNG, errors)
            print(f"wrote: {os.path.relpath(SENSITIVITY_PNG)}")
    if args.trials_from:
        runs = []
        for path in args.trials_from:
            with open(path) as f:
                runs.append(json.load(f))
        try:
            text = json.dumps(trials_table(runs), indent=1, ensure_ascii=False) + "\n"
        except ValueError as err:
            print(f"error: {err}", file=sys.stderr)
            return 2
        old = open(args.trials_out).read() if os.path.exists(args.trials_out) else None
        if old != text:
            stale.append(args.trials_out)
            if not args.check:  # written first: the pages below are rendered from it
                with open(args.trials_out, "w") as f:
                    f.write(text)

    paths = args.files or sorted(
        glob.glob(os.path.join(ROOT, "docs", "results", "[0-9][0-9]_*.json")))
    if not paths:
        print("error: no results files", file=sys.stderr)
        return 2
    files = [load_results(p) for p in paths]
    summary = load_results(args.summary) if args.summary else files[0]
    shipped = weights_sha256(os.path.join(ROOT, "coordar", "checkpoints", "coordar_small"))
    outputs = {args.out: results_markdown(files, PREAMBLE, shipped)}
    trials = next((f for f, p in zip(files, paths)
                   if os.path.abspath(p) == os.path.abspath(args.trials_out)), None)
    for path in args.blocks:
        with open(path) as f:
            text = replace_block(f.read(), summary_table(summary))
        if trials is not None and TRIALS_BEGIN in text:
            text = replace_block(text, trials_summary(trials), TRIALS_BEGIN, TRIALS_END)
        try:
            text = column_blocks(text, {os.path.basename(p): f for p, f in zip(paths, files)})
        except ValueError as err:
            print(f"error: {os.path.relpath(path)}: {err}", file=sys.stderr)
            return 2
        outputs[path] = text

    for path, text in outputs.items():
        old = open(path).read() if os.path.exists(path) else None
        if old == text:
            continue
        stale.append(path)
        if not args.check:
            with open(path, "w") as f:
                f.write(text)
    for path in stale:
        print(f"{'out of date' if args.check else 'wrote'}: {os.path.relpath(path)}")
    return 1 if args.check and stale else 0


if __name__ == "__main__":
    sys.exit(main())
