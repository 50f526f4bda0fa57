"""Aggregation of per-case records into rows, checked on hand-made records with known answers."""

import json
import math

import numpy as np
import pytest

from coordar.bench.report import (
    ROTATION_BINS, ROW_KEYS, aggregate, latest_records, markdown, recall_curve, rotation_bin,
    worst_records, write_json,
)
from coordar.errors import InputError

D = 0.1  # object diameter (m): 0.1 d = 1 cm


def record(case_id, add_m, adds_m=None, rot_deg=10.0, method="m", steps=None, refs=1,
           selector="single", symmetric=False, ms=10.0, vsd=None, mssd_m=None, mspd_px=None):
    ok = add_m is not None
    adds_m = add_m if adds_m is None else adds_m
    return {
        "case_id": case_id, "object": "obj", "method": method, "steps": steps, "refs": refs,
        "selector": selector, "rot_deg": rot_deg, "visib_fract": 1.0, "occluded": False,
        "diameter_m": D, "symmetric": symmetric, "image_width": 640, "ok": ok,
        "error": None if ok else "EstimationError: none", "ms": ms, "reference_index": 0,
        "confidence": None, "add_m": add_m, "adds_m": adds_m if ok else None,
        "mssd_m": (mssd_m if mssd_m is not None else add_m) if ok else None,
        "mspd_px": (mspd_px if mspd_px is not None else 1.0) if ok else None,
        "vsd": vsd if vsd is not None else ([0.0] * 10 if ok else [1.0] * 10),
        "T_est": np.eye(4).tolist() if ok else None, "T_gt": np.eye(4).tolist(),
    }


def test_rotation_bin_edges_are_half_open_and_180_is_in_the_last_bin():
    assert [rotation_bin(a) for a in (0.0, 29.99, 30.0, 59.9, 60.0, 89.9, 90.0, 179.0, 180.0)] == [
        "0-30", "0-30", "30-60", "30-60", "60-90", "60-90", "90-180", "90-180", "90-180"]
    assert [b[0] for b in ROTATION_BINS] == ["0-30", "30-60", "60-90", "90-180"]
    for bad in (-5.0, 181.0, float("nan")):
        with pytest.raises(InputError, match="rot_deg"):
            rotation_bin(bad)


def test_known_recalls_bins_auc_and_failures():
    recs = [record(0, 0.005, rot_deg=10), record(1, 0.02, rot_deg=40),
            record(2, None, rot_deg=70), record(3, 0.009, rot_deg=120),
            record(4, 0.03, rot_deg=150)]
    (row,) = aggregate(recs)
    assert list(row) == list(ROW_KEYS)
    assert row["n"] == 5 and row["failures"] == 1
    assert row["add_01d"] == pytest.approx(40.0)  # 0.005 and 0.009 are below 1 cm
    assert row["adds_01d"] == pytest.approx(40.0)
    # exact AUC over 0..10 cm: mean of clip(1 - e / 0.1); a miss counts 0
    expected_auc = 100 * np.mean([0.95, 0.8, 0.0, 0.91, 0.7])
    assert row["add_auc"] == pytest.approx(expected_auc)
    bins = row["by_rotation_bin"]
    assert {b: bins[b]["n"] for b in bins} == {"0-30": 1, "30-60": 1, "60-90": 1, "90-180": 2}
    assert bins["0-30"]["add_01d"] == 100.0 and bins["30-60"]["add_01d"] == 0.0
    assert bins["60-90"]["add_01d"] == 0.0 and bins["90-180"]["add_01d"] == 50.0
    assert row["ms_per_query"] == pytest.approx(10.0) and row["ms_median"] == pytest.approx(10.0)


def test_bop_average_recall_is_the_mean_of_its_three_parts():
    # VSD errors 0.12 at every tau: correct for thetas 0.15..0.5 (8 of 10) -> 80 %
    # MSSD 0.012 m with d = 0.1: below 0.15 d..0.5 d (8 of 10) -> 80 %
    # MSPD 12 px at 640 px: below 15..50 px (8 of 10) -> 80 %; second sample misses all
    recs = [record(0, 0.001, vsd=[0.12] * 10, mssd_m=0.012, mspd_px=12.0),
            record(1, 0.001, vsd=[1.0] * 10, mssd_m=1.0, mspd_px=1000.0)]
    (row,) = aggregate(recs)
    assert row["ar_vsd"] == pytest.approx(40.0)
    assert row["ar_mssd"] == pytest.approx(40.0)
    assert row["ar_mspd"] == pytest.approx(40.0)
    assert row["ar"] == pytest.approx((row["ar_vsd"] + row["ar_mssd"] + row["ar_mspd"]) / 3)


def test_add_s_uses_adds_for_symmetric_objects_only():
    recs = [record(0, 0.05, adds_m=0.001, symmetric=True),
            record(1, 0.05, adds_m=0.001, symmetric=False)]
    (row,) = aggregate(recs)
    assert row["add_01d"] == 0.0 and row["adds_01d"] == 100.0 and row["add_s_01d"] == 50.0


def test_rows_grouped_and_ordered_and_empty_bins_are_null():
    recs = []
    for sel in ("oracle", "miou"):  # written out of order on purpose
        recs.append(record(0, 0.001, method="coordar", steps=4, refs=8, selector=sel))
    recs.append(record(0, 0.001, method="coordar", steps=4))
    recs.append(record(0, 0.001, method="coordar", steps=1))
    recs.append(record(0, 0.5, method="o3d"))
    rows = aggregate(recs)
    keys = [(r["method"], r["steps"], r["refs"], r["selector"]) for r in rows]
    assert keys == [("coordar", 1, 1, "single"), ("coordar", 4, 1, "single"),
                    ("coordar", 4, 8, "miou"), ("coordar", 4, 8, "oracle"),
                    ("o3d", None, 1, "single")]
    assert rows[0]["by_rotation_bin"]["90-180"] == {"n": 0, "add_01d": None, "adds_01d": None,
                                                    "add_s_01d": None}


def test_a_repeated_record_keeps_the_latest():
    recs = [record(0, 0.5), record(1, 0.001), record(0, 0.001)]
    assert len(latest_records(recs)) == 2
    (row,) = aggregate(recs)
    assert row["n"] == 2 and row["add_01d"] == 100.0


def test_recall_curve_and_worst_records():
    thresholds = np.array([0.01, 0.02, 0.03])
    np.testing.assert_allclose(recall_curve([0.005, 0.015, np.inf], thresholds),
                               [1 / 3, 2 / 3, 2 / 3])
    recs = [record(0, 0.002), record(1, None), record(2, 0.08), record(3, 0.01)]
    (row,) = aggregate(recs)
    assert [r["case_id"] for r in worst_records(recs, row, 3)] == [1, 2, 3]


def test_json_is_strict_and_markdown_has_the_tables(tmp_path):
    recs = [record(0, 0.001, rot_deg=5), record(0, 0.02, method="o3d", rot_deg=5),
            record(0, 0.001, refs=4, selector="miou", rot_deg=5)]
    rows = aggregate(recs)
    path = tmp_path / "results.json"
    write_json(path, {"pairs": 1}, rows)
    text = path.read_text()
    assert "NaN" not in text and "Infinity" not in text
    data = json.loads(text)
    assert data["config"] == {"pairs": 1} and len(data["rows"]) == 3
    md = markdown({"pairs": 1, "refs": 4}, rows)
    assert "## Single reference (1 queries)" in md and "## 4 references" in md
    assert "| m | miou |" in md and "0-30 deg (n=1)" in md
    with pytest.raises(ValueError):
        write_json(path, {"x": float("nan")}, rows)


def test_confidence_rows_and_their_table():
    from coordar.bench.report import confidence_rows

    # four right (1 mm) and two wrong (2 cm) estimates of one variant, with known confidences
    recs = []
    for i, (add_m, conf) in enumerate([(0.001, 0.9), (0.001, 0.8), (0.001, 0.6), (0.001, 0.3),
                                       (0.02, 0.4), (0.02, 0.1)]):
        recs.append(dict(record(i, add_m), confidence=conf))
    recs.append(dict(record(6, None), confidence=None))              # no estimate: left out
    recs.append(dict(record(0, 0.02, selector="oracle", refs=4), confidence=0.9))  # oracle: out
    (row,) = confidence_rows(recs)
    assert (row["method"], row["refs"], row["selector"], row["n"]) == ("m", 1, "single", 6)
    assert row["correct"] == pytest.approx(100 * 4 / 6)
    # 4 x 2 pairs, the right 0.3 below the wrong 0.4 once: 7/8
    assert row["auroc"] == pytest.approx(7 / 8)
    assert [(n, acc) for _, _, n, acc in row["bins"]] == [
        (1, 0.0), (2, 50.0), (1, 100.0), (2, 100.0)]
    md = markdown({"pairs": 6}, aggregate(recs), recs)
    assert "## Confidence against correctness" in md
    assert "| m | 1 | single | 66.7 | 0.875 | - | 0 (1) | 50 (2) | 100 (1) | 100 (2) |" in md
    assert math.isnan(row["auroc_margin"])  # the records carry no margin
    # with margins: the wrong two were close calls (margin 0.1), the right ones clear, so the
    # right 0.3 x 1 is above the wrong 0.4 x 0.1 and the product ranks every pair right
    for r, m in zip(recs, [1.0, 1.0, 1.0, 1.0, 0.1, 0.1]):
        r["margin"] = m
    (row,) = confidence_rows(recs)
    assert row["auroc"] == pytest.approx(7 / 8) and row["auroc_margin"] == pytest.approx(1.0)
    assert "| m | 1 | single | 66.7 | 0.875 | 1.000 |" in markdown({"pairs": 6}, aggregate(recs),
                                                                  recs)
    assert "Confidence" not in markdown({"pairs": 6}, aggregate(recs))


def test_speed_accuracy_rows_are_the_runnable_answers(tmp_path):
    from coordar.bench.report import pareto_rows, plot_speed_accuracy

    recs = []
    for method, ms in (("fast", 50.0), ("default", 400.0), ("o3d", 90.0), ("gt-roc", 40.0)):
        recs.append(record(0, 0.001, method=method, ms=ms))
        recs.append(record(1, 0.5, method=method, ms=3 * ms))
        for sel in ("fused+color", "oracle"):
            recs.append(record(0, 0.001, method=method, refs=8, selector=sel, ms=2 * ms))
    rows = aggregate(recs)
    shown = {(r["method"], r["refs"], r["selector"]) for r in pareto_rows(rows)}
    # no oracle selection and no ground-truth ceiling: neither is an answer a user can get
    assert shown == {(m, k, s) for m in ("fast", "default", "o3d")
                     for k, s in ((1, "single"), (8, "fused+color"))}
    fast = next(r for r in pareto_rows(rows) if r["method"] == "fast" and r["refs"] == 1)
    assert fast["add_s_01d"] == 50.0 and fast["ms_per_query"] == pytest.approx(100.0)
    plot_speed_accuracy(rows, tmp_path / "p.png")
    assert (tmp_path / "p.png").stat().st_size > 1000


def test_the_median_time_is_what_most_queries_wait():
    # a staged search: most queries stop early, one runs every stage
    recs = [record(i, 0.001, ms=ms) for i, ms in enumerate((100.0, 120.0, 110.0, 90.0, 2000.0))]
    (row,) = aggregate(recs)
    assert row["ms_per_query"] == pytest.approx(484.0) and row["ms_median"] == pytest.approx(110.0)
