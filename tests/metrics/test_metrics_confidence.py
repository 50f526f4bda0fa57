import numpy as np
import pytest

from coordar.errors import InputError
from coordar.metrics import accuracy_by_confidence, auroc


def test_auroc_known_cases():
    assert auroc([0.9, 0.8, 0.2, 0.1], [True, True, False, False]) == 1.0   # separated
    assert auroc([0.1, 0.2, 0.8, 0.9], [True, True, False, False]) == 0.0   # reversed
    assert auroc([0.5, 0.5], [True, False]) == 0.5                          # a tie counts 1/2
    # 2 right x 2 wrong = 4 pairs: (0.9 > 0.4), (0.9 > 0.6), (0.5 > 0.4), (0.5 < 0.6) -> 3/4
    assert auroc([0.9, 0.5, 0.4, 0.6], [True, True, False, False]) == pytest.approx(0.75)
    assert np.isnan(auroc([0.3, 0.7], [True, True]))                        # nothing to separate


def test_auroc_matches_the_pair_count_on_random_scores():
    rng = np.random.default_rng(0)
    scores = np.round(rng.random(60), 1)  # many ties
    correct = rng.random(60) < 0.6
    pos, neg = scores[correct], scores[~correct]
    pairs = (pos[:, None] > neg[None]).mean() + 0.5 * (pos[:, None] == neg[None]).mean()
    assert auroc(scores, correct) == pytest.approx(pairs)


def test_accuracy_by_confidence_bins_are_half_open_but_the_last():
    bins = accuracy_by_confidence([0.0, 0.25, 0.3, 0.6, 1.0, 0.9], [0, 1, 0, 1, 1, 0])
    assert [(lo, hi, n) for lo, hi, n, _ in bins] == [
        (0.0, 0.25, 1), (0.25, 0.5, 2), (0.5, 0.75, 1), (0.75, 1.0, 2)]
    assert [acc for *_, acc in bins] == [0.0, 0.5, 1.0, 0.5]
    empty = accuracy_by_confidence([0.1], [True], edges=[0.0, 0.5, 1.0])
    assert empty[1][2] == 0 and np.isnan(empty[1][3])


def test_bad_inputs_are_refused():
    with pytest.raises(InputError, match="same length"):
        auroc([0.1, 0.2], [True])
    with pytest.raises(InputError, match="finite"):
        auroc([0.1, float("nan")], [True, False])
    with pytest.raises(InputError, match="increasing"):
        accuracy_by_confidence([0.1], [True], edges=[0.5, 0.5])
