"""From per-case records to the benchmark's figures: rows, ``results.json``, ``results.md``, PNGs.

A record is the JSON-safe dict of :func:`coordar.bench.runner.make_record` (one case, one
method/steps/refs/selector). :func:`aggregate` groups records into rows with the keys of
``results.json`` (scores in percent, 0 to 100, from :func:`coordar.metrics.summarize`):

    method, steps, refs, selector, n, failures, add_01d, adds_01d, add_s_01d (ADD(-S)),
    add_auc, adds_auc (0..10 cm), ar, ar_vsd, ar_mssd, ar_mspd (BOP19), ms_per_query (the
    mean), ms_median,
    by_rotation_bin: {"0-30" | "30-60" | "60-90" | "90-180": {n, add_01d, adds_01d, add_s_01d}}

The rotation of a record is that of the case's *single* reference (``rot_deg``), for the
K-reference rows too, so every row's bins hold the same queries. Bins are half-open
``[lo, hi)`` except the last, which includes 180. A bin with no case has null scores.
"""

from __future__ import annotations

import json
import math
import os
from typing import Callable, Iterable, Sequence

import numpy as np

from coordar.errors import InputError
from coordar.metrics import (
    ADD_RECALL_FRACTION, BOP19_VSD_TAUS, CONFIDENCE_BIN_EDGES, PoseErrors, accuracy_by_confidence,
    auroc, summarize,
)

#: (name, lo, hi) in degrees.
ROTATION_BINS: tuple[tuple[str, float, float], ...] = (
    ("0-30", 0.0, 30.0), ("30-60", 30.0, 60.0), ("60-90", 60.0, 90.0), ("90-180", 90.0, 180.0))

ROW_KEYS = ("method", "steps", "refs", "selector", "n", "failures", "add_01d", "adds_01d",
            "add_s_01d", "add_auc", "adds_auc", "ar", "ar_vsd", "ar_mssd", "ar_mspd",
            "ms_per_query", "ms_median", "by_rotation_bin")

_SELECTOR_ORDER = ("single", "fitness", "miou", "confidence", "miou+confidence", "oracle")


def rotation_bin(rot_deg: float) -> str:
    """Name of the bin of a relative rotation in degrees (0 <= rot_deg <= 180)."""
    if not (math.isfinite(rot_deg) and -1e-6 <= rot_deg <= 180.0 + 1e-6):
        raise InputError(f"rot_deg: expected an angle in [0, 180] degrees, got {rot_deg}")
    for name, lo, hi in ROTATION_BINS:
        if rot_deg < hi:
            return name
    return ROTATION_BINS[-1][0]


def variant_key(record: dict) -> tuple:
    return (record["method"], record["steps"], record["refs"], record["selector"])


def latest_records(records: Iterable[dict]) -> list[dict]:
    """One record per (case, variant), the last one written (a resumed run may repeat some)."""
    by_key: dict[tuple, dict] = {}
    for r in records:
        by_key[(r["case_id"], *variant_key(r))] = r
    return list(by_key.values())


def errors_from_record(record: dict) -> PoseErrors:
    """The :class:`PoseErrors` a record stores (null errors are misses: ``inf``; VSD 1)."""
    def err(key):
        v = record.get(key)
        return float("inf") if v is None else float(v)

    vsd = record.get("vsd")
    return PoseErrors(
        add_m=err("add_m"), adds_m=err("adds_m"), diameter_m=float(record["diameter_m"]),
        symmetric=bool(record["symmetric"]), mssd_m=err("mssd_m"), mspd_px=err("mspd_px"),
        vsd=np.ones(len(BOP19_VSD_TAUS)) if vsd is None else np.asarray(vsd, np.float64),
        image_width=int(record["image_width"]))


def _recalls(records: list[dict]) -> dict:
    s = summarize([errors_from_record(r) for r in records])
    return {"add_01d": s["add_recall"], "adds_01d": s["adds_recall"],
            "add_s_01d": s["add_or_adds_recall"], "add_auc": s["auc_add"],
            "adds_auc": s["auc_adds"], "ar": s.get("ar"), "ar_vsd": s.get("ar_vsd"),
            "ar_mssd": s.get("ar_mssd"), "ar_mspd": s.get("ar_mspd")}


def _by_variant(records: Iterable[dict]) -> dict[tuple, list[dict]]:
    """The records grouped by :func:`variant_key`, in order of first appearance."""
    groups: dict[tuple, list[dict]] = {}
    for r in records:
        groups.setdefault(variant_key(r), []).append(r)
    return groups


def aggregate(records: Iterable[dict]) -> list[dict]:
    """Rows (dicts with :data:`ROW_KEYS`) of the records, grouped by method/steps/refs/selector.

    Row order: methods in order of first appearance, then steps, references and selector.
    """
    records = latest_records(records)
    groups = _by_variant(records)
    first = {}
    for r in records:
        first.setdefault(r["method"], len(first))

    def order(key):
        method, steps, refs, selector = key
        sel = _SELECTOR_ORDER.index(selector) if selector in _SELECTOR_ORDER else len(
            _SELECTOR_ORDER)
        return (first[method], -1 if steps is None else steps, refs, sel, selector)

    rows = []
    for key in sorted(groups, key=order):
        recs = sorted(groups[key], key=lambda r: r["case_id"])
        method, steps, refs, selector = key
        row = {"method": method, "steps": steps, "refs": refs, "selector": selector,
               "n": len(recs), "failures": sum(not r["ok"] for r in recs)}
        row.update(_recalls(recs))
        row["ms_per_query"] = float(np.mean([r["ms"] for r in recs]))
        # a staged search stops early on some queries: the median is what a query usually waits
        row["ms_median"] = float(np.median([r["ms"] for r in recs]))
        bins = {}
        for name, _, _ in ROTATION_BINS:
            inside = [r for r in recs if rotation_bin(r["rot_deg"]) == name]
            if inside:
                s = _recalls(inside)
                bins[name] = {"n": len(inside), "add_01d": s["add_01d"],
                              "adds_01d": s["adds_01d"], "add_s_01d": s["add_s_01d"]}
            else:
                bins[name] = {"n": 0, "add_01d": None, "adds_01d": None, "add_s_01d": None}
        row["by_rotation_bin"] = bins
        rows.append({k: row[k] for k in ROW_KEYS})
    return rows


# -- files ------------------------------------------------------------------------------
def write_json(path: str | os.PathLike, config: dict, rows: list[dict]) -> None:
    """``{"config": ..., "rows": [...]}``, strict JSON (no NaN/inf), written atomically."""
    text = json.dumps({"config": config, "rows": rows}, indent=2, allow_nan=False)
    tmp = f"{os.fspath(path)}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        f.write(text + "\n")
    os.replace(tmp, path)


def _f(x, digits: int = 1) -> str:
    return "-" if x is None or (isinstance(x, float) and math.isnan(x)) else f"{x:.{digits}f}"


def _label(row: dict) -> str:
    if row["steps"] is None:
        return row["method"]
    steps = f"{row['steps']} step" + ("s" if row["steps"] > 1 else "")
    return f"{row['method']} ({steps})"


def confidence_rows(records: Iterable[dict]) -> list[dict]:
    """Per method/steps/refs/selector (the oracle selector left out): how well the estimate's
    ``confidence`` tells right (ADD(-S) < 0.1 d) from wrong, over the cases with an estimate.

    Each row: ``method``, ``steps``, ``refs``, ``selector``, ``n``, ``correct`` (percent),
    ``auroc`` (:func:`coordar.metrics.auroc`, NaN when all are right or all wrong),
    ``auroc_margin``, the AUROC of the confidence times the estimate's ``margin``
    (:func:`coordar.selection.margin.selection_margin`; NaN when a record has none), and ``bins``,
    ``(low, high, n, percent correct)`` per bin of :data:`CONFIDENCE_BIN_EDGES`.
    """
    scored = [r for r in latest_records(records)
              if r["ok"] and r["selector"] != "oracle" and r.get("confidence") is not None
              and math.isfinite(r["confidence"])]
    rows = []
    for key, recs in _by_variant(scored).items():
        scores = [min(max(float(r["confidence"]), 0.0), 1.0) for r in recs]
        errors = [errors_from_record(r) for r in recs]
        correct = [e.add_or_adds_m < ADD_RECALL_FRACTION * e.diameter_m for e in errors]
        margins = [r.get("margin") for r in recs]
        with_margin = (auroc([s * m for s, m in zip(scores, margins)], correct)
                       if all(m is not None and math.isfinite(m) for m in margins)
                       else float("nan"))
        rows.append({
            "method": key[0], "steps": key[1], "refs": key[2], "selector": key[3],
            "n": len(recs), "correct": 100.0 * float(np.mean(correct)),
            "auroc": auroc(scores, correct), "auroc_margin": with_margin,
            "bins": [(lo, hi, n, 100.0 * acc) for lo, hi, n, acc in
                     accuracy_by_confidence(scores, correct, CONFIDENCE_BIN_EDGES)]})
    return rows


def markdown(config: dict, rows: list[dict], records: Iterable[dict] | None = None) -> str:
    """The tables of ``results.md``: single reference, K references, ADD by rotation bin, and
    with ``records`` how far each variant's confidence can be trusted (:func:`confidence_rows`).
    """
    lines = ["# coordar bench", ""]
    shown = {k: config[k] for k in ("objects", "bop", "split", "pairs", "refs", "resting_poses",
                                    "seed", "noise", "occlusion_rate", "image_size")
             if k in config}
    lines.append(", ".join(f"{k}: {v}" for k, v in shown.items()))
    # the training sources of sim_scenes' library (this package does not import it)
    if set(str(config.get("objects", "")).split("+")) & {"train", "train:uniform",
                                                           "procedural:train"}:
        lines += ["", "**Development run on the training objects (`--dev`): these figures "
                      "flatter the network and are not results.**"]
    lines += ["", "Recalls in percent at 0.1 x diameter; AUC over 0-10 cm; AR is the BOP19 "
              "mean of VSD, MSSD, MSPD. ADD(-S) uses ADD-S for objects flagged symmetric.", ""]
    metric_head = ("| ADD(-S) | ADD | ADD-S | AUC ADD | AUC ADD-S | AR | AR_VSD | AR_MSSD | "
                   "AR_MSPD | ms/query | fails |")
    metric_rule = "|---:" * 11 + "|"

    def metric_cells(r):
        return (f"| {_f(r['add_s_01d'])} | {_f(r['add_01d'])} | {_f(r['adds_01d'])} | "
                f"{_f(r['add_auc'])} | {_f(r['adds_auc'])} | {_f(r['ar'])} | {_f(r['ar_vsd'])} "
                f"| {_f(r['ar_mssd'])} | {_f(r['ar_mspd'])} | {_f(r['ms_per_query'], 0)} | "
                f"{r['failures']}/{r['n']} |")

    single = [r for r in rows if r["refs"] == 1]
    multi = [r for r in rows if r["refs"] > 1]
    if single:
        lines += [f"## Single reference ({single[0]['n']} queries)", "",
                  "| Method " + metric_head, "|---" + metric_rule]
        lines += [f"| {_label(r)} " + metric_cells(r) for r in single]
        lines.append("")
    if multi:
        k = multi[0]["refs"]
        lines += [f"## {k} references, by selector ({multi[0]['n']} queries)", "",
                  "| Method | Selector " + metric_head, "|---|---" + metric_rule]
        lines += [f"| {_label(r)} | {r['selector']} " + metric_cells(r) for r in multi]
        lines.append("")
    if rows:
        bins = rows[0]["by_rotation_bin"]
        head = " | ".join(f"{b} deg (n={bins[b]['n']})" for b, _, _ in ROTATION_BINS)
        lines += ["## ADD / ADD-S at 0.1 d by relative rotation to the single reference", "",
                  f"| Method | Refs | Selector | {head} |", "|---|---:|---" + "|---:" * 4 + "|"]
        for r in rows:
            cells = " | ".join(f"{_f(r['by_rotation_bin'][b]['add_01d'])} / "
                               f"{_f(r['by_rotation_bin'][b]['adds_01d'])}"
                               for b, _, _ in ROTATION_BINS)
            lines.append(f"| {_label(r)} | {r['refs']} | {r['selector']} | {cells} |")
        lines.append("")
    conf = confidence_rows(records) if records is not None else []
    if conf:
        edges = CONFIDENCE_BIN_EDGES
        head = " | ".join(f"conf {lo:g}-{hi:g}" for lo, hi in zip(edges[:-1], edges[1:]))
        lines += ["## Confidence against correctness", "",
                  "AUROC of the estimate's confidence as a test of ADD(-S) < 0.1 d (1: every "
                  "right estimate above every wrong one, 0.5: no information), the same of the "
                  "confidence times the estimate's margin over the best different answer, and "
                  "the percent right (of n) in each confidence bin.", "",
                  f"| Method | Refs | Selector | right % | AUROC | AUROC x margin | {head} |",
                  "|---|---:|---|---:|---:|---:" + "|---:" * (len(edges) - 1) + "|"]
        for c in conf:
            cells = " | ".join(f"{_f(acc, 0)} ({n})" for _, _, n, acc in c["bins"])  # NaN: "-"
            lines.append(f"| {_label(c)} | {c['refs']} | {c['selector']} | {_f(c['correct'])} | "
                         f"{_f(c['auroc'], 3)} | {_f(c['auroc_margin'], 3)} | {cells} |")
        lines.append("")
    return "\n".join(lines)


# -- plots ------------------------------------------------------------------------------
def _plotted_rows(rows: list[dict]) -> list[dict]:
    """Single-reference rows and the K-reference mIoU rows (the curves worth comparing)."""
    return [r for r in rows if r["refs"] == 1 or r["selector"] == "miou"]


def _color(i: int):
    """A distinct colour per plotted row (tab20 has twenty)."""
    import matplotlib.pyplot as plt
    return plt.get_cmap("tab20").colors[i % 20]


def _legend_below(fig, ax) -> None:
    """One legend for both panels, under them, so it hides no bar or curve."""
    handles, labels = ax.get_legend_handles_labels()
    rows = max(1, -(-len(labels) // 4))
    bottom = min(0.45, 0.06 + 0.045 * rows)
    fig.legend(handles, labels, loc="lower center", ncol=4, fontsize=7, frameon=False)
    fig.tight_layout(rect=(0, bottom, 1, 1))


def recall_curve(errors_m: Sequence[float], thresholds_m: np.ndarray) -> np.ndarray:
    """(T,) fraction of errors strictly below each threshold (``inf`` = miss)."""
    e = np.asarray(errors_m, np.float64)[:, None]
    return (e < np.asarray(thresholds_m, np.float64)[None, :]).mean(axis=0)


def plot_recall_curves(records: list[dict], rows: list[dict], path: str | os.PathLike) -> None:
    """ADD and ADD-S recall against the threshold, 0 to 10 cm (one curve per row)."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    records = latest_records(records)
    thresholds = np.linspace(0.0, 0.1, 201)[1:]
    fig, axes = plt.subplots(1, 2, figsize=(11, 5.2), sharey=True)
    for ax, key, title in ((axes[0], "add_m", "ADD"), (axes[1], "adds_m", "ADD-S")):
        for i, row in enumerate(_plotted_rows(rows)):
            recs = [r for r in records if variant_key(r) == (row["method"], row["steps"],
                                                            row["refs"], row["selector"])]
            errs = [np.inf if r[key] is None else r[key] for r in recs]
            style = "-" if row["refs"] == 1 else "--"
            label = _label(row) + ("" if row["refs"] == 1 else f", {row['refs']} refs mIoU")
            ax.plot(thresholds * 100, 100 * recall_curve(errs, thresholds), style, label=label,
                    color=_color(i))
        ax.set_title(f"{title} recall vs threshold")
        ax.set_xlabel("threshold (cm)")
        ax.set_xlim(0, 10)
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("recall (%)")
    _legend_below(fig, axes[0])
    fig.savefig(path, dpi=110)
    plt.close(fig)


def plot_rotation_bins(rows: list[dict], path: str | os.PathLike) -> None:
    """Grouped bars: ADD and ADD-S at 0.1 d per rotation bin, one bar per plotted row."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = _plotted_rows(rows)
    names = [b for b, _, _ in ROTATION_BINS]
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.2), sharey=True)
    width = 0.8 / max(len(shown), 1)
    x = np.arange(len(names))
    for ax, key, title in ((axes[0], "add_01d", "ADD"), (axes[1], "adds_01d", "ADD-S")):
        for i, row in enumerate(shown):
            vals = [row["by_rotation_bin"][b][key] for b in names]
            vals = [np.nan if v is None else v for v in vals]
            label = _label(row) + ("" if row["refs"] == 1 else f", {row['refs']} refs mIoU")
            ax.bar(x - 0.4 + width * (i + 0.5), vals, width, label=label, color=_color(i))
        counts = [rows[0]["by_rotation_bin"][b]["n"] if rows else 0 for b in names]
        ax.set_xticks(x, [f"{b}\n(n={c})" for b, c in zip(names, counts)])
        ax.set_title(f"{title} at 0.1 d by relative rotation (deg)")
        ax.set_ylim(0, 100)
        ax.grid(axis="y", alpha=0.3)
    axes[0].set_ylabel("recall (%)")
    _legend_below(fig, axes[0])
    fig.savefig(path, dpi=110)
    plt.close(fig)


def pareto_rows(rows: list[dict]) -> list[dict]:
    """The rows of the speed-accuracy plot: every single-reference row and every K-reference
    ``fused+color`` row (the presets' selector, which Open3D's hypotheses also get), each with
    its ADD(-S) and time per query; the oracle and ceiling rows are not runnable answers."""
    return [r for r in rows
            if (r["selector"] == "single" or r["selector"] == "fused+color")
            and r["method"] not in ("gt-roc", "tokenizer-oracle")
            and r.get("add_s_01d") is not None and r.get("ms_per_query")]


def plot_speed_accuracy(rows: list[dict], path: str | os.PathLike) -> None:
    """ADD(-S) at 0.1 d against ms per query (log scale), one point per method and step count,
    a panel per reference count: what each preset buys for its time, beside Open3D."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    shown = pareto_rows(rows)
    counts = sorted({r["refs"] for r in shown}) or [1]
    fig, axes = plt.subplots(1, len(counts), figsize=(5.5 * len(counts), 4.6), squeeze=False)
    for ax, k in zip(axes[0], counts):
        for i, row in enumerate(r for r in shown if r["refs"] == k):
            ax.scatter(row["ms_per_query"], row["add_s_01d"], color=_color(i), zorder=3)
            ax.annotate(_label(row), (row["ms_per_query"], row["add_s_01d"]), fontsize=7,
                        xytext=(4, 4), textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel("ms per query")
        ax.set_title(f"{k} reference{'s' if k > 1 else ''}")
        ax.set_ylim(0, 100)
        ax.grid(alpha=0.3, which="both")
    axes[0][0].set_ylabel("ADD(-S) at 0.1 d (%)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def worst_records(records: list[dict], row: dict, count: int) -> list[dict]:
    """The ``count`` records of a row with the largest ADD / diameter (misses first)."""
    recs = [r for r in latest_records(records)
            if variant_key(r) == (row["method"], row["steps"], row["refs"], row["selector"])]

    def badness(r):
        return math.inf if r["add_m"] is None else r["add_m"] / r["diameter_m"]

    return sorted(recs, key=lambda r: (-badness(r), r["case_id"]))[:count]


def plot_worst_cases(records: list[dict], rows: list[dict], load_case: Callable[[int], object],
                     path: str | os.PathLike, per_row: int = 5, max_rows: int = 6) -> None:
    """Gallery: per method (its single-reference row with the most steps), its worst queries,
    cropped around the object, with the object's box under the ground truth (green) and the
    estimate (red), and the model points under the estimate.

    Args:
        load_case: ``case_id -> BenchCase`` (anything with ``query``, ``model_points``).
    """
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    per_method: dict[str, dict] = {}  # each method's single-reference row with most steps
    for r in rows:
        if r["refs"] == 1 and (r["method"] not in per_method
                               or (r["steps"] or 0) > (per_method[r["method"]]["steps"] or 0)):
            per_method[r["method"]] = r
    shown = list(per_method.values())[:max_rows]
    if not shown:
        return
    fig, axes = plt.subplots(len(shown), per_row, figsize=(2.6 * per_row, 3.0 * len(shown)),
                             squeeze=False)
    for ax in axes.ravel():
        ax.axis("off")
    cache: dict[int, object] = {}
    for i, row in enumerate(shown):
        for j, rec in enumerate(worst_records(records, row, per_row)):
            case = cache.get(rec["case_id"])
            if case is None:
                case = cache[rec["case_id"]] = load_case(rec["case_id"])
            _draw_case(axes[i, j], case, rec)
        axes[i, 0].set_ylabel(_label(row), fontsize=8)
    fig.suptitle("Worst single-reference cases: ground-truth box (green) vs estimated box and "
                 "points (red)")
    fig.tight_layout()
    fig.savefig(path, dpi=100)
    plt.close(fig)


def _project(points_obj: np.ndarray, T_cam_obj: np.ndarray, K: np.ndarray) -> np.ndarray:
    pts = points_obj @ np.asarray(T_cam_obj)[:3, :3].T + np.asarray(T_cam_obj)[:3, 3]
    pts = pts[pts[:, 2] > 1e-3]
    return pts[:, :2] / pts[:, 2:3] * np.diag(K)[:2] + K[:2, 2]


#: the 12 edges of a box whose 8 corners are indexed by bits (x, y, z)
_BOX_EDGES = [(a, b) for a in range(8) for b in range(8) if a < b and bin(a ^ b).count("1") == 1]


def _box_corners(points_obj: np.ndarray) -> np.ndarray:
    """(8, 3) corners of the object-frame axis-aligned box of the points."""
    lo, hi = points_obj.min(axis=0), points_obj.max(axis=0)
    return np.array([[(hi if (i >> k) & 1 else lo)[k] for k in range(3)] for i in range(8)])


def _draw_box(ax, corners_obj: np.ndarray, T_cam_obj, K: np.ndarray, color: str) -> None:
    pts = corners_obj @ np.asarray(T_cam_obj)[:3, :3].T + np.asarray(T_cam_obj)[:3, 3]
    if (pts[:, 2] <= 1e-3).any():
        return
    uv = pts[:, :2] / pts[:, 2:3] * np.diag(K)[:2] + K[:2, 2]
    for a, b in _BOX_EDGES:
        ax.plot(uv[[a, b], 0], uv[[a, b], 1], color=color, lw=1.0)


def _draw_case(ax, case, rec: dict) -> None:
    """Query crop; object box and points under the ground truth (lime) and estimate (red)."""
    q = case.query
    H, W = q.shape
    pts = case.model_points[:: max(1, len(case.model_points) // 400)]
    corners = _box_corners(case.model_points)
    uv_gt = _project(pts, rec["T_gt"], q.K)
    v, u = np.nonzero(q.mask)
    lo = np.minimum(uv_gt.min(axis=0), [u.min(), v.min()])
    hi = np.maximum(uv_gt.max(axis=0), [u.max(), v.max()])
    c, half = (lo + hi) / 2, max(hi - lo) * 0.75 + 8
    ax.imshow(q.rgb)
    _draw_box(ax, corners, rec["T_gt"], q.K, "lime")
    if rec["T_est"] is not None:
        uv = _project(pts, rec["T_est"], q.K)
        ax.scatter(uv[:, 0], uv[:, 1], s=1, c="red", alpha=0.5, linewidths=0)
        _draw_box(ax, corners, rec["T_est"], q.K, "red")
        err = "miss" if rec["add_m"] is None else f"ADD {rec['add_m'] / rec['diameter_m']:.2f} d"
    else:
        err = "failed"
    ax.set_xlim(max(c[0] - half, 0), min(c[0] + half, W))
    ax.set_ylim(min(c[1] + half, H), max(c[1] - half, 0))
    name = rec["object"].replace("random_urdfs/", "")
    ax.set_title(f"#{rec['case_id']} {name}\n{rec['rot_deg']:.0f} deg, {err}", fontsize=7)
    ax.axis("on")
    ax.set_xticks([])
    ax.set_yticks([])


def write_report(out_dir: str | os.PathLike, config: dict, records: list[dict],
                 load_case: Callable[[int], object] | None = None, gallery: int = 5
                 ) -> list[dict]:
    """Write ``results.json``, ``results.md`` and the PNGs into ``out_dir``; return the rows."""
    rows = aggregate(records)
    write_json(os.path.join(out_dir, "results.json"), config, rows)
    with open(os.path.join(out_dir, "results.md"), "w") as f:
        f.write(markdown(config, rows, records))
    if rows:
        plot_recall_curves(records, rows, os.path.join(out_dir, "recall_vs_threshold.png"))
        plot_rotation_bins(rows, os.path.join(out_dir, "accuracy_by_rotation.png"))
        plot_speed_accuracy(rows, os.path.join(out_dir, "speed_accuracy.png"))
        if load_case is not None and gallery > 0:
            plot_worst_cases(records, rows, load_case, os.path.join(out_dir, "worst_cases.png"),
                             per_row=gallery)
    return rows
