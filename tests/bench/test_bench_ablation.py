"""benchmarks/bench_ablation.py: each arm's bench becomes one row of the ablation table."""

import importlib.util
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("bench_ablation",
                                              ROOT / "benchmarks/bench_ablation.py")
ab = importlib.util.module_from_spec(spec)
spec.loader.exec_module(ab)


def _row(steps, value, method="coordar", refs=1):
    bins = {b: {"add_01d": value - i} for i, b in enumerate(("0-30", "30-60", "60-90", "90-180"))}
    return {"method": method, "steps": steps, "refs": refs, "selector": "single",
            "add_s_01d": value, "ar": value / 2, "by_rotation_bin": bins}


def test_a_row_reads_one_and_four_steps_of_the_network_alone():
    results = {"rows": [_row(1, 90.0, refs=8), _row(4, 33.0), _row(1, 40.0), _row(1, 70.0, "o3d")]}
    row = ab.arm_row("tokens", "-", results, {"step": 4800, "elapsed_s": 6000.0})
    assert row == ["tokens", "-", "4800", "100", "40.0", "20.0", "40", "39", "38", "37", "33.0"]
    assert len(row) == len(ab.COLUMNS)
    reg = ab.arm_row("regression", "head", {"rows": [_row(1, 55.0)]}, {"step": 1, "elapsed_s": 60})
    assert reg[-1] == "-"  # no 4-step row: a regression head has no generation steps


def test_bench_args_are_the_network_alone_on_shared_settings(tmp_path):
    args = ab.bench_args("test", 100, 0, "ckpt", "1,4", tmp_path)
    assert args[args.index("--methods") + 1] == "coordar"
    assert args[args.index("--refs") + 1] == "1" and args[args.index("--steps") + 1] == "1,4"
    assert "--dev" not in args and "--resume" in args
    assert "--dev" in ab.bench_args("train", 100, 0, "ckpt", "1", tmp_path, dev=True)


def test_no_trained_arm_is_an_error(tmp_path, capsys):
    assert ab.main(["--runs", str(tmp_path), "--out", str(tmp_path / "o"),
                    "--json", str(tmp_path / "t.json")]) == 2
    assert "no trained model" in capsys.readouterr().out
    assert not (tmp_path / "t.json").exists()


def test_an_arm_benched_elsewhere_keeps_its_row_only_from_the_same_cases(tmp_path, capsys):
    table = tmp_path / "t.json"
    command = ("python benchmarks/bench_ablation.py --runs RUNS/ablation --objects test "
               "--pairs 100 --seed 0")
    row = ["RGB-only query", "no query-geometry encoder", "900", "60", "20.0", "10.0",
           "50", "20", "5", "0", "21.0"]
    table.write_text(ab.json.dumps(ab.table([row], command, "test", 100, 0)))
    assert ab.main(["--runs", str(tmp_path / "none"), "--out", str(tmp_path / "o"),
                    "--json", str(table)]) == 0
    assert "row kept" in capsys.readouterr().out
    assert ab.json.loads(table.read_text())["rows"] == [row]
    # another draw of cases: the old row does not belong in its table
    assert ab.main(["--runs", str(tmp_path / "none"), "--out", str(tmp_path / "o"),
                    "--json", str(table), "--seed", "1"]) == 2
    assert ab.json.loads(table.read_text())["rows"] == [row]  # the file is left as it was


def test_an_arm_short_of_its_step_budget_is_benched_on_a_development_set_only(
        tmp_path, capsys, monkeypatch):
    arm = tmp_path / "runs" / "parallel"
    arm.mkdir(parents=True)
    (arm / "config.json").write_text(ab.json.dumps({"train": {"loop": {"max_steps": 1500}}}))
    (arm / "model.json").write_text(ab.json.dumps(
        {"kind": "estimator", "config": {"model": {"head": "tokens"}},
         "meta": {"step": 1059, "elapsed_s": 2800.0}}))
    assert ab.main(["--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "o"),
                    "--json", str(tmp_path / "t.json")]) == 2  # nothing benched, nothing written
    assert "still training (1059 of 1500 steps)" in capsys.readouterr().out
    assert not (tmp_path / "o" / "parallel").exists()
    # a development set benches it at its step (the bench itself stubbed out)
    calls = []
    monkeypatch.setattr("coordar_cli.main.main", lambda argv: calls.append(argv) or 1)
    assert ab.main(["--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "o"), "--dev",
                    "--objects", "train", "--json", str(tmp_path / "t.json")]) == 1
    out = calls[0][calls[0].index("--out") + 1]
    assert out == str(tmp_path / "o" / "parallel" / "step1059") and "--dev" in calls[0]
