"""Recall at 0.1 d, AUC of the accuracy-threshold curve, BOP average recall, summary."""

from __future__ import annotations

import numpy as np
import pytest

from coordar.metrics.recall import auc, average_recall, recall_at_diameter, summarize_errors
from coordar.metrics.thresholds import (
    BOP19_MSSD_FRACTIONS, BOP19_VSD_DELTA_M, BOP19_VSD_TAUS, BOP19_VSD_THETAS, mspd_thresholds_px,
)


def _reference_grid() -> np.ndarray:
    """The BOP toolkit's own construction of its 0.05..0.50 grids (eval_bop19_pose.py)."""
    return np.arange(0.05, 0.51, 0.05)


def test_convention_bop19_grids_are_the_reference_doubles():
    """Bit for bit the reference evaluation's grid: the decimal literals 0.05, 0.1, ..., 0.5,
    except 0.15 and 0.35, which the toolkit's construction puts one ulp above."""
    expected = [0.05, 0.1, np.nextafter(0.15, 1.0), 0.2, 0.25, 0.3, np.nextafter(0.35, 1.0), 0.4,
                0.45, 0.5]
    for grid in (BOP19_VSD_TAUS, BOP19_VSD_THETAS, BOP19_MSSD_FRACTIONS):
        assert grid.dtype == np.float64 and grid.shape == (10,)
        assert grid.tolist() == expected
        assert grid.tolist() == _reference_grid().tolist()
        assert grid[5] == 0.3  # not 0.30000000000000004, as np.arange(1, 11) * 0.05 gives
    assert BOP19_VSD_DELTA_M == 0.015
    assert mspd_thresholds_px(640).tolist() == [5.0, 10.0, 15.0, 20.0, 25.0, 30.0, 35.0, 40.0,
                                                45.0, 50.0]
    assert mspd_thresholds_px(1280).tolist() == list(np.arange(10.0, 101.0, 10.0))


@pytest.mark.parametrize("k", range(10))
def test_convention_an_error_on_a_grid_point_scores_as_the_reference(k):
    """The reference counts an estimate correct when ``error < threshold`` (strict). An error
    equal to the published value ``(k + 1) / 20`` passes exactly the thresholds the reference's
    grid passes: at 0.3 it fails its own threshold, at 0.15 and 0.35 it passes (the toolkit's
    thresholds there lie one ulp above the decimal)."""
    error = (k + 1) / 20  # the nearest double to the published decimal
    reference = _reference_grid()
    expected = float(np.mean(error < reference))
    assert average_recall([error], BOP19_VSD_THETAS) == expected
    assert average_recall([error], BOP19_MSSD_FRACTIONS) == expected
    # By hand: the thresholds above the error, plus its own where the toolkit's is one ulp above.
    own = 1 if k in (2, 6) else 0
    assert expected == (9 - k + own) / 10


def test_an_error_of_exactly_03_is_not_within_03():
    e = np.array([0.3])
    assert not bool((e < BOP19_VSD_THETAS[5])[0])
    assert average_recall(e, BOP19_VSD_THETAS) == 0.4  # 0.35, 0.4, 0.45, 0.5
    assert average_recall([np.nextafter(0.3, 0.0)], BOP19_VSD_THETAS) == 0.5


def test_convention_recall_threshold_is_strict():
    assert recall_at_diameter([0.1], 1.0) == 0.0
    assert recall_at_diameter([0.0999], 1.0) == 1.0


def test_recall_at_diameter_uses_each_sample_diameter():
    errors = [0.005, 0.015, 0.015, np.inf]
    assert recall_at_diameter(errors, 0.1) == 0.25
    assert recall_at_diameter(errors, [0.1, 0.1, 0.2, 0.2]) == 0.5
    assert recall_at_diameter(errors, 0.1, fraction=0.2) == 0.75


def test_auc_of_a_constant_error_by_hand():
    """Accuracy is 0 below the error e and 1 above: area (0.1 - e) / 0.1 = 1 - 10 e."""
    assert auc(np.full(7, 0.02)) == pytest.approx(0.8, rel=1e-12)
    assert auc([0.0, 0.0]) == 1.0
    assert auc([0.1, 0.5, np.inf]) == 0.0
    # Half the samples at 2 cm, half missed: half the area.
    assert auc([0.02, np.inf]) == pytest.approx(0.4, rel=1e-12)


def test_exact_auc_is_the_limit_of_a_fine_threshold_grid():
    rng = np.random.default_rng(0)
    errors = rng.exponential(0.03, size=200)
    step = 0.1 / 1000
    thresholds = (np.arange(1000) + 0.5) * step  # midpoints of 1000 steps of 0.1 mm
    grid = np.mean(errors[:, None] < thresholds[None, :])
    assert auc(errors) == pytest.approx(grid, abs=1e-3)


def test_posecnn_auc_by_hand():
    """VOC-style: N samples at e give e/N + (0.1 - e), over 0.1; a single one gives 1."""
    n, e = 4, 0.02
    assert auc(np.full(n, e), method="posecnn") == pytest.approx((e / n + 0.1 - e) / 0.1)
    assert auc([0.03], method="posecnn") == pytest.approx(1.0)
    assert auc([0.2, np.inf], method="posecnn") == 0.0
    # Steps at 1 and 3 cm out of 3 samples (the third missed):
    # widths 0.01 at 1/3, 0.02 at 2/3, 0.07 at 2/3  -> (0.01/3 + 0.02*2/3 + 0.07*2/3) / 0.1
    assert auc([0.03, np.inf, 0.01], method="posecnn") == pytest.approx(
        (0.01 / 3 + 0.09 * 2 / 3) / 0.1)


def test_posecnn_auc_overestimates_the_exact_area_by_at_most_one_over_n():
    rng = np.random.default_rng(1)
    for n in (5, 50, 500):
        errors = rng.uniform(0, 0.15, size=n)
        gap = auc(errors, method="posecnn") - auc(errors)
        assert -1e-12 <= gap <= 1.0 / n


def test_average_recall_by_hand():
    errors = [0.5, 1.5, np.inf]
    # correct at thresholds 1, 2: [1, 1], [0, 1], [0, 0] -> 3 of 6
    assert average_recall(errors, [1.0, 2.0]) == 0.5
    # Per-sample thresholds (N, M): the second sample gets [2, 4] -> 4 of 6
    assert average_recall(errors, [[1.0, 2.0], [2.0, 4.0], [1.0, 2.0]]) == pytest.approx(4 / 6)
    # (N, K) errors: VSD-like, one column per tau; the mean runs over all of them.
    # cells below [0.1, 0.5]: 0.0 -> 2, 0.3 -> 1, 0.3 -> 1, 1.0 -> 0: 4 of 8
    assert average_recall([[0.0, 0.3], [0.3, 1.0]], [0.1, 0.5]) == 0.5


def test_summary_of_perfect_estimates_is_one_hundred_percent():
    n = 3
    zeros = np.zeros(n)
    out = summarize_errors(zeros, zeros, 0.1, mssd_m=zeros, mspd_px=zeros,
                           vsd_errors=np.zeros((n, 10)), image_width=640)
    assert out.pop("num_samples") == 3
    assert set(out) == {"add_recall", "adds_recall", "add_or_adds_recall", "auc_add", "auc_adds",
                        "ar_mssd", "ar_mspd", "ar_vsd", "ar"}
    assert all(v == 100.0 for v in out.values())


def test_summary_by_hand():
    add_m = np.array([0.005, 0.02, 0.02, 0.05])
    adds_m = np.array([0.005, 0.005, 0.02, 0.009])
    diameter = 0.1
    out = summarize_errors(
        add_m, adds_m, diameter, symmetric=[False, True, False, False],
        mssd_m=[0.004, 0.012, 0.031, np.inf],  # passes 10, 8, 4, 0 of 10 thresholds
        mspd_px=[4.0, 12.0, 100.0, 0.0],  # at width 1280: thresholds 10..100 -> 10, 9, 0, 10
        vsd_errors=np.array([[0.0] * 10, [0.26] * 10, [1.0] * 10, [0.1] * 5 + [1.0] * 5]),
        image_width=1280,
    )
    assert out["add_recall"] == 25.0
    assert out["adds_recall"] == 75.0
    assert out["add_or_adds_recall"] == 50.0
    assert out["auc_add"] == pytest.approx(100 * np.mean(1 - add_m / 0.1))
    assert out["auc_adds"] == pytest.approx(100 * np.mean(1 - adds_m / 0.1))
    assert out["ar_mssd"] == pytest.approx(100 * 22 / 40)
    assert out["ar_mspd"] == pytest.approx(100 * 29 / 40)
    # VSD: 100 cells each; 100, 50 (theta 0.3..0.5 beat 0.26), 0, 5 cols x 8 thetas = 40
    assert out["ar_vsd"] == pytest.approx(100 * 190 / 400)
    assert out["ar"] == pytest.approx((out["ar_mssd"] + out["ar_mspd"] + out["ar_vsd"]) / 3)


def test_summary_leaves_out_bop_scores_not_given():
    out = summarize_errors([0.0], [0.0], 0.1, mssd_m=[0.0])
    assert "ar_mssd" in out and "ar" not in out and "ar_vsd" not in out
