"""Render the documentation's results tables from benchmark JSON.

    .venv/bin/python scripts/results_tables.py            # docs/results.md and the README block
    .venv/bin/python scripts/results_tables.py --check    # exit 1 if either is out of date

After a fresh ``coordar bench --out bench_out/main``, copy its ``results.json`` over
``docs/results/01_test_seed0.json`` (keeping the config's ``title``, ``command`` and ``note``)
and run the script again.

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
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from coordar.bench.tables import (  # noqa: E402
    load_results, replace_block, results_markdown, summary_table,
)

PREAMBLE = """\
Every figure of this page was measured with the shipped checkpoint
(`coordar/checkpoints/coordar_small`) on a 2-core CPU; each section names the command that
produced it and each row the commit of the code it ran. `scripts/measure_all.sh` (`make bench`)
re-runs them all.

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
    args = parser.parse_args(argv)

    paths = args.files or sorted(
        glob.glob(os.path.join(ROOT, "docs", "results", "[0-9][0-9]_*.json")))
    if not paths:
        print("error: no results files", file=sys.stderr)
        return 2
    files = [load_results(p) for p in paths]
    summary = load_results(args.summary) if args.summary else files[0]
    outputs = {args.out: results_markdown(files, PREAMBLE)}
    for path in args.blocks:
        with open(path) as f:
            outputs[path] = replace_block(f.read(), summary_table(summary))

    stale = []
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
