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
                     _row("default", 1, "single", 75.0, 71.5, 2100.0),
                     _row("o3d", 1, "single", 50.0, 55.0, 90.0),
                     _row("coordar", 2, "miou", 50.0, 44.0, 160.0),
                     _row("coordar", 2, "oracle", 100.0, 99.0, 160.0),
                     _row("default", 2, "fused+color", 100.0, 97.5, 3000.0),
                     _row("o3d", 2, "fitness", 75.0, 80.0, 180.0),
                     _row("gt-roc", 1, "single", 100.0, 100.0, 40.0)]}


def test_summary_table_of_a_tiny_bench_file(tiny):
    lines = summary_table(tiny).splitlines()
    assert lines[:2] == ["| references | method | ADD(-S) | AR | ms/query |",
                         "|---:|---|---:|---:|---:|"]
    assert lines[2:8] == [
        "| 1 | CoordAR, default pipeline | 75.0 | 71.5 | 2100 |",
        "| 1 | CoordAR network alone | 25.0 | 30.2 | 80 |",
        "| 1 | Open3D FPFH + RANSAC + ICP | 50.0 | 55.0 | 90 |",
        "| 2 | CoordAR, default pipeline (`fused+color`) | 100.0 | 97.5 | 3000 |",
        "| 2 | CoordAR network alone (`miou`) | 50.0 | 44.0 | 160 |",
        "| 2 | Open3D FPFH + RANSAC + ICP (`fitness`) | 75.0 | 80.0 | 180 |"]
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
