"""Confidence calibration: reliability bins, precision thresholds, the two-threshold rule."""

import math

import numpy as np
import pytest

from coordar.bench.calibration import (
    SCORES, labelled, precision_threshold, reliability, score_of, two_threshold_rule,
    wilson_lower,
)
from coordar.errors import InputError


def _record(conf, margin, add_m, diameter=0.1, symmetric=False, adds_m=None, refs=1,
            selector="single", case_id=0, ok=True):
    return {"case_id": case_id, "method": "default", "steps": None, "refs": refs,
            "selector": selector, "ok": ok, "confidence": conf, "margin": margin,
            "add_m": add_m, "adds_m": add_m if adds_m is None else adds_m,
            "diameter_m": diameter, "symmetric": symmetric, "image_width": 640,
            "mssd_m": None, "mspd_px": None, "vsd": None}


def test_reliability_counts_and_fractions():
    scores = [0.05, 0.15, 0.15, 0.95, 1.0]
    right = [False, True, False, True, True]
    bins = reliability(scores, right, edges=(0.0, 0.1, 0.2, 0.9, 1.0))
    assert [b.n for b in bins] == [1, 2, 0, 2]
    assert bins[0].fraction_right == 0.0 and bins[1].fraction_right == 0.5
    assert math.isnan(bins[2].fraction_right)
    assert bins[3].fraction_right == 1.0          # the last bin is closed: 1.0 is in it


def test_precision_threshold_lowest_that_reaches_the_target():
    # scores 0.1 .. 1.0; right from 0.5 up except 0.7
    scores = np.round(np.arange(1, 11) / 10, 2)
    right = [s >= 0.5 and s != 0.7 for s in scores]
    t = precision_threshold(scores, right, precision=0.8)
    # accepting >= 0.5: 6 estimates, 5 right (0.833 >= 0.8); >= 0.4: 5 of 7 (0.714)
    assert t.threshold == pytest.approx(0.5)
    assert (t.n_accepted, t.n) == (6, 10)
    assert t.precision == pytest.approx(5 / 6) and t.coverage == pytest.approx(0.6)
    assert 0.0 < t.precision_lower95 < t.precision
    # 100 %: only 0.8 and above are all right
    t = precision_threshold(scores, right, precision=1.0)
    assert t.threshold == pytest.approx(0.8) and t.n_accepted == 3


def test_precision_threshold_with_the_lower_bound_is_stricter():
    # 20 right above 0.5, then one wrong at 0.45, then 20 right below
    scores = np.r_[np.linspace(1.0, 0.55, 20), 0.45, np.linspace(0.4, 0.01, 20)]
    right = [True] * 20 + [False] + [True] * 20
    point = precision_threshold(scores, right, precision=0.95)
    assert point.threshold == pytest.approx(0.01) and point.n_accepted == 41   # 40 of 41
    strict = precision_threshold(scores, right, precision=0.85, bound=True)
    # all 41: 40/41 right, lower bound 0.891 >= 0.85; but at 0.95 even 20 of 20 is not enough
    assert strict.threshold == pytest.approx(0.01)
    assert strict.precision_lower95 >= 0.85
    none = precision_threshold(scores, right, precision=0.95, bound=True)
    assert none.threshold is None           # 20/20 has a lower bound of 0.88 < 0.95


def test_precision_threshold_keeps_ties_together():
    # two estimates at 0.6, one right and one wrong: a threshold cannot split them
    t = precision_threshold([0.9, 0.6, 0.6], [True, True, False], precision=0.9)
    assert t.threshold == pytest.approx(0.9) and t.n_accepted == 1


def test_precision_threshold_none_when_unreachable():
    t = precision_threshold([0.9, 0.5], [False, True], precision=0.95)
    assert t.threshold is None and t.coverage == 0.0 and t.n_accepted == 0
    assert t.as_dict()["precision"] is None       # NaN is written as null


def test_two_threshold_rule_finds_the_margin_cut():
    # wrong estimates: high confidence with low margin (a turned-round pose), and low
    # confidence; a confidence cut alone cannot drop the first kind
    conf = [0.9, 0.9, 0.8, 0.8, 0.9, 0.2]
    margin = [0.5, 0.6, 0.4, 0.7, 0.01, 0.9]
    right = [True, True, True, True, False, False]
    rule = two_threshold_rule(conf, margin, right, precision=1.0)
    assert rule.threshold == pytest.approx(0.8) and rule.min_margin == pytest.approx(0.4)
    assert rule.n_accepted == 4 and rule.precision == 1.0
    assert precision_threshold(conf, right, precision=1.0).threshold is None


def test_wilson_lower_bound():
    assert math.isnan(wilson_lower(0, 0))
    assert wilson_lower(0, 10) == 0.0
    assert wilson_lower(10, 10) == pytest.approx(1 / (1 + 1.6448536269514722 ** 2 / 10))
    assert wilson_lower(95, 100) < 0.95
    with pytest.raises(InputError):
        wilson_lower(11, 10)


def test_records_rightness_and_scores():
    recs = [_record(0.8, 0.5, 0.005),                       # 5 mm of 10 cm: right
            _record(0.9, 0.2, 0.02, case_id=1),              # 2 cm: wrong
            _record(0.7, 0.9, 0.05, adds_m=0.002, symmetric=True, case_id=2),  # ADD-S: right
            _record(0.4, None, 0.001, case_id=3),            # no margin: left out
            _record(None, None, None, ok=False, case_id=4),  # no estimate: left out
            _record(0.9, 0.9, 0.0, selector="oracle", case_id=5),
            _record(0.9, 0.9, 0.0, refs=8, selector="fused+color", case_id=6)]
    scores, right = labelled(recs, "default", refs=1)
    assert right.tolist() == [True, False, True]
    assert scores["confidence"].tolist() == [0.8, 0.9, 0.7]
    assert scores["confidence*margin"] == pytest.approx([0.4, 0.18, 0.63])
    assert score_of({"confidence": 1.2, "margin": 0.5}, "confidence*margin") == 0.5  # clipped
    scores8, right8 = labelled(recs, "default", refs=8)
    assert right8.tolist() == [True] and set(scores8) == set(SCORES)


@pytest.mark.parametrize("args", [
    ([0.1, 0.2], [True]),                 # lengths differ
    ([], []),                             # nothing to calibrate
    ([0.1, float("nan")], [True, False]),  # non-finite score
    ([0.1, 0.2], [1, 0]),                 # not booleans
])
def test_bad_inputs_refused(args):
    with pytest.raises(InputError):
        precision_threshold(*args)


def test_bad_precision_and_score_refused():
    with pytest.raises(InputError, match="precision"):
        precision_threshold([0.5], [True], precision=0.0)
    with pytest.raises(InputError, match="precision"):
        two_threshold_rule([0.5], [0.5], [True], precision=1.5)
    with pytest.raises(InputError, match="score"):
        score_of({"confidence": 0.5}, "iou")
