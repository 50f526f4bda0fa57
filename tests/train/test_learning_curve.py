"""scripts/learning_curve.py: snapshots become bench ablations and rows become curve points."""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("learning_curve", ROOT / "scripts/learning_curve.py")
lc = importlib.util.module_from_spec(spec)
spec.loader.exec_module(lc)


def _snapshot(run: Path, step: int, elapsed_s: float) -> None:
    (run / "snapshots").mkdir(parents=True, exist_ok=True)
    (run / "snapshots" / f"step{step:06d}.json").write_text(
        json.dumps({"meta": {"step": step, "elapsed_s": elapsed_s}}))


def test_snapshots_are_points_in_hours_benched_alone_on_shared_cases(tmp_path):
    _snapshot(tmp_path, 900, 5400.0)
    _snapshot(tmp_path, 300, 1800.0)
    points = lc.snapshots(tmp_path)
    assert [(n, h) for n, _, h in points] == [("step000300", 0.5), ("step000900", 1.5)]
    args = lc.bench_args("train", 50, 3, tmp_path / "b", "ckpt")
    assert args[:2] == ["bench", "--objects"] and "--dev" in args and "--resume" in args
    assert args[args.index("--refs") + 1] == "1" and args[args.index("--steps") + 1] == "1"
    assert args[args.index("--checkpoint") + 1] == "ckpt"
    a, b = lc.point_dir(tmp_path / "set", "a"), lc.point_dir(tmp_path / "set", "b")
    (a / "cases" / "case.npz").write_text("x")
    assert (b / "cases" / "case.npz").read_text() == "x"  # one cache for every point


def test_a_run_that_continues_another_starts_at_its_hours(tmp_path):
    _snapshot(tmp_path, 300, 1800.0)
    pts = lc.curve_checkpoints("prev/model", 1.5, lc.snapshots(tmp_path))
    assert [(n, c, h) for n, c, h in pts] == [
        ("start", "prev/model", 1.5), ("step000300", str(tmp_path / "snapshots/step000300"), 2.0)]
    assert lc.curve_checkpoints("shipped", 0.0, [])[0] == ("start", "shipped", 0.0)


def test_curve_point_reads_the_single_reference_network_row(tmp_path):
    def row(method, value, refs=1, selector="single"):
        return {"method": method, "refs": refs, "selector": selector, "n": 10,
                "add_s_01d": value, "by_rotation_bin": {"0-30": {"add_s_01d": value + 1}}}

    results = tmp_path / "results.json"
    results.write_text(json.dumps({"rows": [row("coordar", 99.0, 8, "miou"), row("o3d", 50.0),
                                            row("coordar", 41.0)]}))
    got = lc.curve_point(results, "step000300", 0.5)
    assert (got["name"], got["hours"], got["n"], got["add_s_01d"]) == ("step000300", 0.5, 10, 41.0)
    assert got["by_rotation_bin"] == {"0-30": 42.0}


def test_a_run_replaces_its_own_entry_and_keeps_the_other_runs(tmp_path):
    def entry(label, value):
        return {"label": label, "start": "ckpt",
                "curves": {"train": [{"name": "start", "hours": 0.0, "add_s_01d": value}]}}

    first = lc.merge_runs(None, entry("run 1", 40.0), 100, 11)
    both = lc.merge_runs(first, entry("run 2", 45.0), 100, 11)
    again = lc.merge_runs(both, entry("run 2", 47.0), 100, 11)
    assert [r["label"] for r in again["runs"]] == ["run 1", "run 2"]
    assert [r["curves"]["train"][0]["add_s_01d"] for r in again["runs"]] == [40.0, 47.0]
    with pytest.raises(ValueError, match="--pairs 100"):  # other cases: not comparable
        lc.merge_runs(again, entry("run 3", 50.0), 50, 11)
    lc.plot(again, tmp_path / "curve.png")
    assert (tmp_path / "curve.png").stat().st_size > 1000


def test_the_shipped_curve_file_reads_as_runs():
    curves = json.loads((ROOT / "docs/results/learning_curve.json").read_text())
    assert curves["runs"] and all(r["curves"]["train"][0]["name"] == "start"
                                  for r in curves["runs"])
