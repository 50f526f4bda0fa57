"""The documentation's results tables: rendered from bench JSON by scripts/results_tables.py."""

from __future__ import annotations

import importlib.util
import json
from pathlib import Path

import pytest

from coordar.bench.tables import (
    BEGIN_MARKER, END_MARKER, check_results, replace_block, results_markdown, row_role,
    summary_rows, summary_table,
)
from coordar.errors import InputError

ROOT = Path(__file__).resolve().parents[2]


def _row(method, refs, selector, add_s, ar, ms, **extra):
    """A row as bench's results.json writes it (no label, role or commit)."""
    bins = {b: {"n": 1, "add_01d": 100.0, "adds_01d": 100.0, "add_s_01d": 100.0}
            for b in ("0-30", "30-60", "60-90", "90-180")}
    return {"method": method, "steps": 1, "refs": refs, "selector": selector, "n": 4,
            "failures": 0, "add_01d": add_s, "adds_01d": 100.0, "add_s_01d": add_s,
            "add_auc": 90.0, "adds_auc": 95.0, "ar": ar, "ar_vsd": ar, "ar_mssd": ar,
            "ar_mspd": ar, "ms_per_query": ms, "by_rotation_bin": bins, **extra}


@pytest.fixture
def tiny():
    """Four cases, one and two references, as a bench run of three methods would give."""
    return {"config": {"objects": "test", "pairs": 4, "refs": 2, "seed": 0,
                       "command": "coordar bench --objects test --pairs 4 --refs 2"},
            "rows": [_row("coordar", 1, "single", 25.0, 30.25, 80.4),
                     _row("default", 1, "single", 75.0, 71.5, 2100.0, ms_median=1500.0),
                     _row("o3d", 1, "single", 50.0, 55.0, 90.0),
                     _row("coordar", 2, "miou", 50.0, 44.0, 160.0),
                     _row("coordar", 2, "oracle", 100.0, 99.0, 160.0),
                     _row("default", 2, "fused+color", 100.0, 97.5, 3000.0),
                     _row("o3d", 2, "fitness", 75.0, 80.0, 180.0),
                     _row("gt-roc", 1, "single", 100.0, 100.0, 40.0)]}


def test_summary_table_of_a_tiny_bench_file(tiny):
    lines = summary_table(tiny).splitlines()
    assert lines[:2] == ["| references | method | ADD(-S) | AR | ms/query | median ms |",
                         "|---:|---|---:|---:|---:|---:|"]
    assert lines[2:8] == [
        "| 1 | CoordAR, default pipeline | 75.0 | 71.5 | 2100 | 1500 |",
        "| 1 | CoordAR network alone | 25.0 | 30.2 | 80 | - |",
        "| 1 | Open3D FPFH + RANSAC + ICP | 50.0 | 55.0 | 90 | - |",
        "| 2 | CoordAR, default pipeline (`fused+color`) | 100.0 | 97.5 | 3000 | - |",
        "| 2 | CoordAR network alone (`miou`) | 50.0 | 44.0 | 160 | - |",
        "| 2 | Open3D FPFH + RANSAC + ICP (`fitness`) | 75.0 | 80.0 | 180 | - |"]
    assert lines[-1] == "`coordar bench --objects test --pairs 4 --refs 2`"


def test_roles_inferred_or_given(tiny):
    roles = [row_role(r) for r in tiny["rows"]]
    assert roles == ["network", "default", "o3d", "network", None, "default", "o3d", None]
    # a given role wins, and the last row of a role is the one shown
    tiny["rows"].append(_row("fast", 1, "single", 60.0, 61.0, 120.0, role="network"))
    assert summary_rows(tiny)[1]["method"] == "fast"


def test_missing_figures_render_as_dashes(tiny):
    for key in ("ar", "ms_per_query"):
        del tiny["rows"][1][key]
    tiny["rows"][1]["add_s_01d"] = None
    assert "| 1 | CoordAR, default pipeline | - | - | - |" in summary_table(tiny)


def test_results_page_has_every_row_and_the_commit_column_only_when_given(tiny):
    page = results_markdown([tiny], preamble="Figures of a test.")
    assert page.startswith("# Results\n")
    assert "Figures of a test." in page and "| code |" not in page
    assert ("| gt-roc (1 step) | 100.0 | 100.0 | 90.0 | 100.0 | 100 | 100 | 100 | 100 | 40 |"
            in page)
    assert "| coordar (1 step) | `oracle` | 100.0 | 99.0 | 160 |" in page
    tiny["rows"][0]["commit"] = "abc1234"
    assert "| 80 | abc1234 |" in results_markdown([tiny])
    assert "Weights:" not in page
    tiny["config"]["weights_sha256"] = "0123456789abcdef" * 4
    assert ("Weights: coordar_small (shipped), SHA-256 `0123456789ab`."
            in results_markdown([tiny]))
    assert ("Weights: coordar_small (shipped), SHA-256 `0123456789ab`."
            in results_markdown([tiny], shipped_sha256="0123456789abcdef" * 4))
    assert ("Weights: coordar_small (an earlier shipped checkpoint), SHA-256 `0123456789ab`."
            in results_markdown([tiny], shipped_sha256="f" * 64))
    tiny["config"]["checkpoint"] = "/runs/ft/model"
    assert "Weights: model, SHA-256 `0123456789ab`." in results_markdown([tiny])
    assert ("Weights: model, SHA-256 `0123456789ab`."
            in results_markdown([tiny], shipped_sha256="f" * 64))


def test_a_plain_table_file():
    table = {"kind": "table", "title": "Latency", "command": "python bench.py",
             "columns": ["what", "ms"], "rows": [["network", "29.9"]]}
    page = results_markdown([check_results(table)])
    assert "## Latency\n\n`python bench.py`\n\n| what | ms |\n|---|---:|\n| network | 29.9 |" in page
    with pytest.raises(InputError, match="rows\\[0\\]"):
        check_results({**table, "rows": [["a"]]})


@pytest.mark.parametrize("bad, match", [
    ([], "JSON object"),
    ({"rows": []}, "config"),
    ({"config": {}, "rows": [{"method": "o3d", "refs": 1}]}, "selector"),
    ({"config": {}, "rows": [{"method": "o3d", "refs": 1, "selector": "single",
                              "role": "best"}]}, "role"),
])
def test_bad_files_are_refused(bad, match):
    with pytest.raises(InputError, match=match):
        check_results(bad)


def test_replace_block_keeps_the_markers_and_the_rest():
    text = f"# t\n\nabove\n{BEGIN_MARKER}\nold\nlines\n{END_MARKER}\nbelow\n"
    out = replace_block(text, "| new |\n")
    assert out == f"# t\n\nabove\n{BEGIN_MARKER}\n| new |\n{END_MARKER}\nbelow\n"
    assert replace_block(out, "| new |\n") == out
    with pytest.raises(InputError, match="results:begin"):
        replace_block("no markers\n", "x")
    with pytest.raises(InputError, match="results:end"):
        replace_block(f"{END_MARKER}\n{BEGIN_MARKER}\n", "x")


def _script():
    spec = importlib.util.spec_from_file_location("results_tables",
                                                  ROOT / "scripts" / "results_tables.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def test_the_script_writes_the_page_and_the_block_then_finds_them_current(tmp_path, tiny):
    src = tmp_path / "run.json"
    src.write_text(json.dumps(tiny))
    readme = tmp_path / "README.md"
    readme.write_text(f"intro\n{BEGIN_MARKER}\n{END_MARKER}\nend\n")
    argv = [str(src), "--out", str(tmp_path / "results.md"), "--blocks", str(readme)]
    script = _script()
    assert script.main(argv + ["--check"]) == 1
    assert script.main(argv) == 0
    assert "| 2 | CoordAR network alone (`miou`) | 50.0 | 44.0 | 160 |" in readme.read_text()
    assert readme.read_text().endswith(f"{END_MARKER}\nend\n")
    assert (tmp_path / "results.md").read_text().startswith("# Results\n")
    assert script.main(argv + ["--check"]) == 0


def test_the_committed_docs_are_the_rendering_of_the_committed_json():
    """README.md, docs/model_card.md and docs/results.md hold what the script renders from
    docs/results/NN_*.json: run `python scripts/results_tables.py` after changing either."""
    assert _script().main(["--check"]) == 0


def _trials_run(task, sources, success, **config):
    """A results.json as ``graspkit trials`` writes it (the keys the table reads)."""
    base = {"objects": "test", "trials": 50, "seed": 0, "refs": 8, "references": "station",
            "look_again": False, "distractors": [2, 5], "no_depth_noise": False,
            "task": task, "commit": "abc1234",
            "command": f"graspkit trials --task {task} --pose-source {','.join(sources)}"}
    rows = []
    for source, rate in zip(sources, success):
        rows.append({"pose_source": source, "task": task, "trials": 50, "success_rate": rate,
                     "pick_rate": 100.0, "failure_reasons": {} if rate == 100 else
                     {"missed_target": 2, "dropped": 1}, "gave_up_reasons": {},
                     "mean_rot_err_deg": 0.0 if source == "gt" else 41.6,
                     "mean_trans_err_mm": 0.0 if source == "gt" else 3.25,
                     "median_final_pos_err_cm": 0.08 if task == "reorient" else None,
                     "median_final_rot_err_deg": 2.44 if task == "reorient" else None,
                     "s_per_trial": 4.321})
    return {"config": {**base, **config}, "rows": rows}


def test_the_trials_table_has_a_row_per_task_and_source_and_every_command():
    table = _script().trials_table([_trials_run("reorient", ["o3d", "gt"], [48.0, 94.0]),
                                    _trials_run("pick", ["gt"], [100.0]),
                                    _trials_run("pick", ["coordar"], [98.0])])
    assert check_results(table) is table
    assert table["command"] == ["graspkit trials --task reorient --pose-source o3d,gt",
                                "graspkit trials --task pick --pose-source gt",
                                "graspkit trials --task pick --pose-source coordar"]
    assert [row[:4] for row in table["rows"]] == [
        ["pick", "ground truth", "50", "100.0"],
        ["pick", "CoordAR (8 references, default preset)", "50", "98.0"],
        ["reorient", "ground truth", "50", "94.0"],
        ["reorient", "Open3D FPFH + RANSAC + ICP", "50", "48.0"]]
    assert table["rows"][0][5:] == ["none", "0°", "0.0 mm", "-", "4.32"]
    assert table["rows"][3][5:] == ["dropped 1, missed_target 2", "42°", "3.2 mm",
                                    "0.8 mm, 2.4°", "4.32"]
    assert "50 trials per task" in table["note"] and "seed 0" in table["note"]
    assert "commit abc1234" in table["note"]
    page = results_markdown([table])
    assert "```bash\ngraspkit trials --task reorient --pose-source o3d,gt\n" in page


@pytest.mark.parametrize("runs, match", [
    ([], "at least one"),
    ([_trials_run("pick", ["gt"], [100.0]), _trials_run("pick", ["gt"], [98.0], seed=1)],
     "seed"),
    ([_trials_run("pick", ["gt"], [100.0]), _trials_run("pick", ["gt"], [98.0])], "twice"),
    ([_trials_run("pick", ["gt"], [100.0]),
      _trials_run("reorient", ["gt"], [98.0], look_again=True, look_mode="fuse")], "look_mode"),
    ([_trials_run("pick", ["gt"], [100.0], command=None)], "command"),
])
def test_the_trials_table_refuses_runs_it_cannot_put_in_one_table(runs, match):
    with pytest.raises(ValueError, match=match):
        _script().trials_table(runs)


def test_the_script_makes_the_trials_table_then_renders_it(tmp_path):
    runs = []
    for i, task in enumerate(("pick", "reorient")):
        path = tmp_path / f"run{i}.json"
        path.write_text(json.dumps(_trials_run(task, ["gt"], [100.0])))
        runs.append(str(path))
    table = tmp_path / "04_trials.json"
    readme = tmp_path / "README.md"
    readme.write_text(f"{BEGIN_MARKER}\n{END_MARKER}\n<!-- trials:begin -->\nold\n"
                      "<!-- trials:end -->\n")
    bench = tmp_path / "01.json"
    bench.write_text(json.dumps({"config": {}, "rows": []}))
    argv = [str(bench), str(table), "--out", str(tmp_path / "results.md"), "--blocks",
            str(readme), "--trials-out", str(table), "--trials-from", *runs]
    assert _script().main(argv) == 0
    assert json.loads(table.read_text())["rows"][1][:2] == ["reorient", "ground truth"]
    assert "| reorient | ground truth | 50 | 100.0 |" in (tmp_path / "results.md").read_text()
    block = readme.read_text().split("<!-- trials:begin -->\n")[1].split("\n<!-- trials:end")[0]
    assert block.splitlines()[:4] == ["| task (success %) | ground truth |", "|---|---:|",
                                      "| `pick` | 100.0 |", "| `reorient` | 100.0 |"]
    assert _script().main(argv + ["--check"]) == 0


def test_the_trials_summary_puts_sources_in_columns():
    table = _script().trials_table([_trials_run("pick", ["gt", "o3d"], [100.0, 92.0]),
                                    _trials_run("reorient", ["gt"], [96.0])])
    lines = _script().trials_summary(table).splitlines()
    assert lines[:4] == ["| task (success %) | ground truth | Open3D FPFH + RANSAC + ICP |",
                         "|---|---:|---:|", "| `pick` | 100.0 | 92.0 |",
                         "| `reorient` | 96.0 | - |"]
    assert lines[5].startswith("50 trials per task and pose source")


def _sensitivity_run(**config):
    """A sensitivity.json as ``graspkit sensitivity`` writes it (the keys the table reads)."""
    base = {"rotation_deg": [0.0, 45.0], "translation_mm": [10.0], "trials_per_bin": 4,
            "tasks": ["pick", "reorient"], "seed": 0, "objects": "test", "refs": 8,
            "source_median_errors": {"o3d": [44.85, 0.71], "coordar": [1.54, 0.49]},
            "command": "graspkit sensitivity --trials-per-bin 4", "commit": "abc1234"}
    rows = []
    for task, rates in (("pick", (100.0, 75.0, 100.0)), ("reorient", (100.0, 25.0, 50.0))):
        for (sweep, rot, trans), rate in zip((("rotation", 0.0, 0.0), ("rotation", 45.0, 0.0),
                                              ("translation", 0.0, 10.0)), rates):
            rows.append({"task": task, "sweep": sweep, "rotation_deg": rot,
                         "translation_mm": trans, "trials": 4, "success_rate": rate})
    return {"config": {**base, **config}, "rows": rows}


def test_the_sensitivity_table_has_a_row_per_task_and_a_column_per_bin():
    table = _script().sensitivity_table(_sensitivity_run())
    assert check_results(table) is table
    assert table["columns"] == ["task", "0°", "45°", "10 mm"]
    assert table["rows"] == [["pick", "100", "75", "100"], ["reorient", "100", "25", "50"]]
    assert table["command"] == ["graspkit sensitivity --trials-per-bin 4"]
    assert "4 trials per bin" in table["note"] and "commit abc1234" in table["note"]
    assert "CoordAR 1.5°, 0.5 mm; Open3D 44.9°, 0.7 mm" in table["note"]
    with pytest.raises(ValueError, match="command"):
        _script().sensitivity_table(_sensitivity_run(command=None))


def test_a_table_block_gets_the_named_columns_of_its_file():
    tables = {"08_x.json": {"kind": "table", "columns": ["references", "queries", "ADD(-S)"],
                            "rows": [["station", "80", "86.2"], ["onboard", "80", "50.0"]]}}
    text = ("intro\n<!-- table 08_x.json | references | ADD(-S) -->\nstale\n"
            "<!-- table end -->\noutro\n")
    out = _script().column_blocks(text, tables)
    assert out == ("intro\n<!-- table 08_x.json | references | ADD(-S) -->\n"
                   "| references | ADD(-S) |\n|---|---:|\n| station | 86.2 |\n"
                   "| onboard | 50.0 |\n<!-- table end -->\noutro\n")
    assert _script().column_blocks(out, tables) == out  # rendering is stable
    with pytest.raises(ValueError, match="no columns"):
        _script().column_blocks(text.replace("| ADD(-S) -->", "| AR -->"), tables)
    with pytest.raises(ValueError, match="not a"):
        _script().column_blocks(text.replace("08_x", "09_y"), tables)
