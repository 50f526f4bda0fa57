"""benchmarks/study_misses.py: right pixels of a ROC map, a case's record, the table by bin."""

import importlib.util
from pathlib import Path

import numpy as np
import pytest

from coordar.bench.oracles import GroundTruthRocNet
from coordar.estimator import EstimatorConfig, PoseEstimator
from coordar.geometry.roc import RocFrame
from tests.bench.test_bench_runner import case  # noqa: F401 (the fixture)

ROOT = Path(__file__).resolve().parents[2]
spec = importlib.util.spec_from_file_location("study_misses", ROOT / "benchmarks/study_misses.py")
sm = importlib.util.module_from_spec(spec)
spec.loader.exec_module(sm)


def test_right_pixels_are_those_within_the_tolerance_of_the_true_point():
    frame = RocFrame(center=np.array([0.0, 0.0, 0.5]), diameter=0.2)
    rng = np.random.default_rng(0)
    true = rng.random((4, 4, 3))
    pred = true.copy()
    pred[0:2, :, 0] += 0.04  # 8 mm off: within 0.05 d = 10 mm
    pred[2, :, 1] -= 0.06  # 12 mm off
    valid = np.ones((4, 4), bool)
    valid[3] = False  # no prediction there
    valid_true = np.ones((4, 4), bool)
    valid_true[:, 0] = False  # no true point there
    got = sm.right_pixels(pred, valid, true, valid_true, frame, 0.05)
    want = np.zeros((4, 4), bool)
    want[0:2, 1:] = True
    np.testing.assert_array_equal(got, want)


def test_the_truth_as_the_network_is_right_with_every_pixel(case):  # noqa: F811
    truth = GroundTruthRocNet(resolution=64)
    est = PoseEstimator(truth, EstimatorConfig(refine_icp=False, virtual_views=0,
                                               symmetry_flips=False))
    rec = sm.case_record(est, truth, case)
    assert rec["right"] and rec["right_with_right_pixels"]
    assert rec["right_pixel_share"] == pytest.approx(1.0)
    assert rec["estimated_rot_deg"] == pytest.approx(case.rot_deg, abs=1.0)
    assert rec["bin"] == sm.rotation_bin(case.rot_deg) and rec["case_id"] == 7


def test_table_counts_rights_and_under_turned_misses_by_bin():
    def rec(b, rot, right, good, share, est):
        return {"bin": b, "rot_deg": rot, "right": right, "right_with_right_pixels": good,
                "right_pixel_share": share, "estimated_rot_deg": est}

    records = [rec("0-30", 10, True, True, 0.6, 9), rec("0-30", 20, False, True, 0.1, 40),
               rec("60-90", 80, False, False, 0.0, 45), rec("60-90", 70, False, True, 0.2, 35),
               rec("60-90", 65, False, False, 0.0, float("nan")),
               rec("60-90", 75, True, True, 0.4, 70)]
    columns, rows = sm.misses_table(records)
    assert columns[:4] == ["rotation", "cases", "right", "right pixels only"]
    assert [r[0] for r in rows] == ["0-30", "60-90", "all"]
    assert rows[0][1:] == ["2", "1", "2", "60% / 10%", "0 of 1", "40 / 20"]
    assert rows[1][1:] == ["4", "1", "2", "40% / 0%", "2 of 3", "40 / 75"]
    assert rows[2][1:4] == ["6", "2", "4"] and rows[2][5] == "2 of 4"
