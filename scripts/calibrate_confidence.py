"""Calibrate the estimate's confidence and margin on development records: reliability plot and
the threshold that reaches a stated precision.

    coordar bench --objects train --dev --pairs 100 --refs 8 --seed 11 --methods default \
        --out ~/coordar-runs/calib/train
    coordar bench --objects procedural:train --dev --pairs 100 --refs 8 --seed 12 \
        --methods default --out ~/coordar-runs/calib/procedural
    python scripts/calibrate_confidence.py ~/coordar-runs/calib/train \
        ~/coordar-runs/calib/procedural --method default \
        --png docs/images/reliability.png --json docs/results/07_calibration.json

Each ``DEV_OUT_DIR`` is a ``coordar bench --dev`` output folder (``cases.jsonl`` and
``run_config.json`` or ``results.json``); the test split is refused. The records are pooled
over the folders and calibrated apart for the single-reference rows and the K-reference rows
of ``--method``. For each of the scores ``confidence``, ``margin`` and ``confidence*margin``
(and the two-threshold rule ``confidence >= a and margin >= b``) it reports the AUROC as a test
of "ADD(-S) < 0.1 d", the reliability bins and the lowest threshold whose accepted estimates
are right at least ``--precision`` of the time, with the coverage it keeps. It also evaluates
the library's current :class:`coordar.types.LookAgainPolicy` on the same records, and says
whether the records' preset is the one the code has now (rerun the bench when it is not).

Reads records only (seconds); the JSON is a ``"kind": "table"`` results file
(``scripts/results_tables.py`` renders it) with the full calibration under ``"calibration"``.
"""

from __future__ import annotations

import argparse
import datetime
import json
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import numpy as np  # noqa: E402

from coordar.bench.calibration import (  # noqa: E402
    SCORES, labelled, precision_threshold, score_summary, two_threshold_rule, wilson_lower,
)
from coordar.types import LookAgainPolicy  # noqa: E402

DEV_OBJECTS = ("train", "train:uniform", "procedural:train")
#: Precisions at which the JSON also records each score's coverage (how well it separates).
PRECISIONS = (0.9, 0.95, 0.98, 0.99)


def _git(*args: str) -> str | None:
    try:
        return subprocess.run(["git", *args], cwd=ROOT, capture_output=True, text=True,
                              check=True).stdout.strip() or None
    except (OSError, subprocess.CalledProcessError):
        return None


def load_dev_dir(path: str) -> tuple[dict, list[dict]]:
    """A bench folder's config and records; refuses anything but a development set."""
    config = None
    for name in ("results.json", "run_config.json"):
        f = os.path.join(path, name)
        if os.path.exists(f):
            data = json.load(open(f))
            config = data.get("config", data)
            break
    if config is None:
        raise SystemExit(f"error: {path}: no results.json or run_config.json")
    if config.get("objects") not in DEV_OBJECTS:
        raise SystemExit(f"error: {path}: objects {config.get('objects')!r} is not a "
                         f"development set ({', '.join(DEV_OBJECTS)}); calibrate on those only")
    with open(os.path.join(path, "cases.jsonl")) as f:
        records = [json.loads(line) for line in f if line.strip()]
    return config, records


def preset_check(config: dict, method: str) -> dict:
    """Whether the records' preset ``method`` equals the code's :data:`PRESETS` entry now."""
    recorded = (config.get("estimator") or {}).get(method)
    out = {"preset": method, "recorded": recorded is not None}
    try:
        from dataclasses import asdict, replace

        from coordar.estimator import PRESETS
    except ImportError as exc:  # the estimator's dependencies are missing: say so, go on
        out["matches_code"] = None
        out["why"] = str(exc)
        return out
    if method not in PRESETS or recorded is None:
        out["matches_code"] = None
        return out
    now = json.loads(json.dumps(asdict(replace(PRESETS[method], seed=config.get("seed", 0)))))
    out["matches_code"] = now == recorded
    out["differs_in"] = sorted(k for k in set(now) | set(recorded) if now.get(k) != recorded.get(k))
    return out


def groups_of(records: list[dict], method: str) -> list[tuple[str, int, str]]:
    """(name, refs, selector) of each non-oracle row of ``method`` in the records."""
    keys = sorted({(r["refs"], r["selector"]) for r in records
                   if r["method"] == method and r["selector"] != "oracle"})
    return [(f"{k} reference{'s' if k > 1 else ''} ({sel})", k, sel) for k, sel in keys]


def policy_on(policy: LookAgainPolicy, scores: dict, right: np.ndarray) -> dict:
    """Precision and coverage of the library's policy on calibration scores."""
    accepted = np.array([policy.accepts_scores(c, m) for c, m in
                         zip(scores["confidence"], scores["margin"])], bool)
    k, n = int(right[accepted].sum()), int(accepted.sum())
    return {"n_accepted": n, "n": int(len(right)), "coverage": n / max(len(right), 1),
            "precision": k / n if n else None,
            "precision_lower95": wilson_lower(k, n) if n else None}


def policy_score(policy: LookAgainPolicy) -> tuple[str, float]:
    """The score a one-threshold policy puts its threshold on, and the threshold."""
    for name, value in (("confidence*margin", policy.min_product),
                        ("margin", policy.min_margin), ("confidence", policy.min_confidence)):
        if value > 0:
            return name, value
    return "confidence", 0.0


def plot(groups: dict, path: str) -> None:
    """Per group: fraction right per bin of each score; the library policy's score drawn bold
    with the bin counts, its threshold dashed with its precision and coverage."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(groups), figsize=(5.2 * len(groups), 4.2), squeeze=False)
    for ax, (name, g) in zip(axes[0], groups.items()):
        chosen, threshold = policy_score(LookAgainPolicy.calibrated(g["refs"]))
        for score, style in zip(SCORES, ("o-", "s--", "^:")):
            bins = g["scores"][score]["bins"]
            x = [(lo + hi) / 2 for lo, hi, n, f in bins if n]
            y = [100 * f for lo, hi, n, f in bins if n]
            ax.plot(x, y, style, label=score, alpha=1.0 if score == chosen else 0.45,
                    lw=2 if score == chosen else 1)
            if score == chosen:
                for lo, hi, n, f in bins:
                    if n:
                        ax.annotate(str(n), ((lo + hi) / 2, 100 * f), textcoords="offset points",
                                    xytext=(0, 6), ha="center", fontsize=7)
        lp = g["library_policy"]
        if threshold > 0 and lp["precision"] is not None:
            ax.axvline(threshold, color="k", ls="--", lw=1)
            ax.text(threshold, 4, f" {chosen} >= {threshold:g}:\n {100 * lp['precision']:.1f} % "
                    f"right, keeps {100 * lp['coverage']:.0f} %", fontsize=8, va="bottom")
        ax.set_title(f"{name}: {g['n']} estimates, {g['right']:.0f} % right", fontsize=9)
        ax.set_xlim(0, 1)
        ax.set_ylim(0, 105)
        ax.set_xlabel("score (bin centre; numbers: estimates in the bin)")
        ax.set_ylabel("right (ADD(-S) < 0.1 d), %")
        ax.grid(alpha=0.3)
        ax.legend(fontsize=8, loc="lower left")
    fig.suptitle("Reliability of the estimate's scores on the development sets", fontsize=10)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _pct(x) -> str:
    return "-" if x is None else f"{100 * x:.1f}"


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dirs", nargs="+", metavar="DEV_OUT_DIR",
                        help="coordar bench --dev output folders")
    parser.add_argument("--method", default="default", help="the bench method row to calibrate")
    parser.add_argument("--precision", type=float, default=0.95,
                        help="fraction of accepted estimates that must be right")
    parser.add_argument("--bound", action="store_true",
                        help="the one-sided 95 %% lower bound of the precision must reach "
                             "--precision (allows for how few estimates were counted)")
    parser.add_argument("--png", help="reliability plot to write")
    parser.add_argument("--json", help="results file to write")
    args = parser.parse_args(argv)

    sources, records = [], []
    for d in args.dirs:
        config, recs = load_dev_dir(d)
        path = os.path.join(d, "cases.jsonl")
        sources.append({
            "objects": config.get("objects"), "pairs": config.get("pairs"),
            "refs": config.get("refs"), "seed": config.get("seed"),
            "cases_hash": config.get("cases_hash"), "records": len(recs),
            "written": datetime.datetime.fromtimestamp(os.path.getmtime(path)).isoformat(
                timespec="minutes"),
            **preset_check(config, args.method)})
        records += [{**r, "case_id": (len(sources), r["case_id"])} for r in recs]
    groups = {}
    for name, refs, selector in groups_of(records, args.method):
        scores, right = labelled(records, args.method, refs=refs, selector=selector)
        if not len(right):
            continue
        coverage = {f"{p:g}": {s: precision_threshold(scores[s], right, p, args.bound).coverage
                               for s in SCORES} for p in PRECISIONS}
        for p in PRECISIONS:
            coverage[f"{p:g}"]["confidence&margin"] = two_threshold_rule(
                scores["confidence"], scores["margin"], right, p, args.bound).coverage
        groups[name] = {"refs": refs, "selector": selector, "n": int(len(right)),
                        "right": 100.0 * float(right.mean()),
                        "scores": score_summary(scores, right, args.precision, args.bound),
                        "coverage_at_precision": coverage,
                        "library_policy": policy_on(LookAgainPolicy.calibrated(refs), scores,
                                                    right)}
    if not groups:
        raise SystemExit(f"error: no scored records of method {args.method!r}")

    head = _git("rev-parse", "--short", "HEAD")
    print(f"calibrating {args.method!r} at precision {args.precision:.0%}"
          f"{' (its 95 % lower bound)' if args.bound else ''} (code {head})")
    for s in sources:
        match = {True: "same preset as the code now", False: "preset differs from the code now "
                 f"in {s.get('differs_in')}: rerun the bench", None: "preset not compared"}[
                     s.get("matches_code")]
        print(f"  {s['objects']} seed {s['seed']}: {s['records']} records written "
              f"{s['written']}, {match}")
    rows = []
    for name, g in groups.items():
        print(f"\n{name}: {g['n']} estimates, {g['right']:.1f} % right")
        for score, summary in g["scores"].items():
            t = summary["threshold"]
            rule = ("-" if t["threshold"] is None else
                    f">= {t['threshold']:.3f}" if t.get("min_margin") is None else
                    f"conf >= {t['threshold']:.3f} & margin >= {t['min_margin']:.3f}")
            auroc = summary.get("auroc")
            print(f"  {score:18s} AUROC {'-' if auroc is None else f'{auroc:.3f}':>5s}  {rule:34s}"
                  f" precision {_pct(t['precision'])} % (lower 95 % {_pct(t['precision_lower95'])})"
                  f", coverage {_pct(t['coverage'])} %")
            rows.append([name, score, str(g["n"]), f"{g['right']:.1f}",
                         "-" if auroc is None else f"{auroc:.3f}", rule, _pct(t["precision"]),
                         _pct(t["precision_lower95"]), _pct(t["coverage"])])
        print("  coverage % at precision " + ", ".join(
            f"{p}: " + " / ".join(f"{100 * c:.0f}" for c in cov.values())
            for p, cov in g["coverage_at_precision"].items())
            + f"  ({' / '.join(next(iter(g['coverage_at_precision'].values())))})")
        lp = g["library_policy"]
        policy = LookAgainPolicy.calibrated(g["refs"])
        print(f"  library policy {policy.describe()}: precision {_pct(lp['precision'])} % "
              f"(lower 95 % {_pct(lp['precision_lower95'])}), coverage {_pct(lp['coverage'])} %")
        rows.append([name, f"library: {policy.describe()}", str(g["n"]), f"{g['right']:.1f}",
                     "-", "-", _pct(lp["precision"]), _pct(lp["precision_lower95"]),
                     _pct(lp["coverage"])])

    if args.png:
        plot(groups, args.png)
        print(f"\nwrote {args.png}")
    if args.json:
        benches = "; ".join(
            f"`coordar bench --objects {s['objects']} --dev --pairs {s['pairs']} --refs "
            f"{s['refs']} --seed {s['seed']} --methods {args.method}`" for s in sources)
        rel = [os.path.relpath(p, ROOT) if os.path.abspath(p).startswith(ROOT) else p
               for p in (args.png, args.json) if p]
        command = ("python scripts/calibrate_confidence.py DEV_OUT_DIR... --method "
                   f"{args.method} --precision {args.precision:g}"
                   + (" --bound" if args.bound else "")
                   + (f" --png {rel[0]}" if args.png else "")
                   + (f" --json {rel[-1]}" if args.json else ""))
        out = {
            "kind": "table",
            "title": "Confidence calibration (development sets)",
            "command": command,
            "note": (f"Development sets only (training objects: their figures flatter the "
                     f"network, and held-out objects are right less often at the same score). "
                     f"Records: {benches}, the `{args.method}` preset. An estimate is right "
                     f"when ADD(-S) < 0.1 d. Per score: AUROC as a test of right, and the "
                     f"lowest threshold whose accepted estimates are right at least "
                     f"{args.precision:.0%} of the time"
                     + (" (by the one-sided 95 % Wilson lower bound of their precision)"
                        if args.bound else "") + f", with the precision measured (and its "
                     f"one-sided 95 % Wilson lower bound) and the coverage (share of the "
                     f"estimates accepted); the last row of each group is the library's "
                     f"`LookAgainPolicy`. Calibrated at code {head}"
                     + ("; the records' preset differs from the code's in "
                        + ", ".join(sorted({k for s in sources for k in s.get("differs_in") or []}))
                        + " (records written " + ", ".join(s["written"] for s in sources) + ")"
                        if any(s.get("matches_code") is False for s in sources) else "")
                     + "."),
            "columns": ["rows", "score", "n", "right %", "AUROC", "accept when",
                        "precision %", "lower 95 %", "coverage %"],
            "rows": rows,
            "calibration": {"method": args.method, "precision": args.precision,
                            "code": head, "sources": sources, "groups": groups,
                            "bound": args.bound,
                            "library_policy": {name: LookAgainPolicy.calibrated(g["refs"]).as_dict()
                                               for name, g in groups.items()}},
        }
        os.makedirs(os.path.dirname(os.path.abspath(args.json)), exist_ok=True)
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
            f.write("\n")
        print(f"wrote {args.json}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
