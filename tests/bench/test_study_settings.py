"""benchmarks/study_settings.py: settings side by side, each against the first, as table rows."""

import importlib.util
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("study_settings",
                                              ROOT / "benchmarks/study_settings.py")
st = importlib.util.module_from_spec(spec)
spec.loader.exec_module(st)


def test_rows_count_the_cases_each_setting_wins_and_loses_against_the_first():
    # set A: 4 cases in bins 0-30, 0-30, 90-180, 90-180; set B: 2 cases
    results = {
        ("A", 0, 1): [("0-30", True, 100.0), ("0-30", True, 300.0), ("90-180", False, 200.0),
                      ("90-180", True, 400.0)],
        ("A", 1, 1): [("0-30", True, 10.0), ("0-30", False, 30.0), ("90-180", True, 20.0),
                      ("90-180", False, 40.0)],
        ("B", 0, 1): [("30-60", False, 50.0), ("30-60", False, 70.0)],
        ("B", 1, 1): [("30-60", True, 5.0), ("30-60", False, 7.0)],
    }
    columns, rows = st.settings_table(results, ["defaults", "no flips"])
    assert columns[:6] == ["set", "settings", "refs", "cases", "ADD(-S)", "won / lost"]
    assert columns[-2:] == ["ms mean", "ms median"]
    assert [r[:6] for r in rows] == [
        ["A", "defaults", "1", "4", "75.0", "-"],
        ["A", "no flips", "1", "4", "50.0", "1 / 2"],
        ["B", "defaults", "1", "2", "0.0", "-"],
        ["B", "no flips", "1", "2", "50.0", "1 / 0"],
    ]
    bins = dict(zip(columns[6:-2], rows[1][6:-2]))
    assert bins == {"0-30": "50", "30-60": "-", "60-90": "-", "90-180": "50"}
    assert rows[0][-2:] == ["250", "250"] and rows[3][-2:] == ["6", "6"]


def test_overrides_are_typed_and_unknown_fields_refused():
    assert st.parse_config("virtual_views=0,symmetry_flips=false") == {
        "virtual_views": 0, "symmetry_flips": False}
    assert st.parse_config("") == {}
    with pytest.raises(Exception, match="unknown EstimatorConfig field"):
        st.parse_config("virtual_rolls=1")
