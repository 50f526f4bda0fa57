"""How well a confidence score tells right estimates from wrong ones.

``auroc`` is the area under the ROC curve of the score as a classifier of "correct" (the
Mann-Whitney U statistic over all (correct, wrong) pairs, ties counting one half): 1 when every
correct estimate scores above every wrong one, 0.5 for a score that knows nothing.
``accuracy_by_confidence`` is the reliability table: the fraction correct in each score bin.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
from scipy.stats import rankdata

from coordar.errors import InputError

#: Score bin edges of :func:`accuracy_by_confidence` (confidences are in [0, 1]).
CONFIDENCE_BIN_EDGES = (0.0, 0.25, 0.5, 0.75, 1.0)


def _paired(scores, correct) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(scores, np.float64).ravel()
    c = np.asarray(correct, bool).ravel()
    if s.shape != c.shape:
        raise InputError(f"scores and correct: expected the same length, got {s.size} and "
                         f"{c.size}")
    if not np.isfinite(s).all():
        raise InputError("scores: expected finite values")
    return s, c


def auroc(scores: Sequence[float], correct: Sequence[bool]) -> float:
    """Area under the ROC curve of ``scores`` (N,) for the labels ``correct`` (N,) bool, in
    [0, 1]; NaN when all estimates are right or all are wrong (nothing to separate)."""
    s, c = _paired(scores, correct)
    n_pos, n_neg = int(c.sum()), int((~c).sum())
    if n_pos == 0 or n_neg == 0:
        return float("nan")
    ranks = rankdata(s)  # average ranks: a tie between a right and a wrong estimate counts 1/2
    return float((ranks[c].sum() - n_pos * (n_pos + 1) / 2.0) / (n_pos * n_neg))


def accuracy_by_confidence(scores: Sequence[float], correct: Sequence[bool],
                           edges: Sequence[float] = CONFIDENCE_BIN_EDGES
                           ) -> list[tuple[float, float, int, float]]:
    """``(low, high, n, fraction correct)`` for each bin ``[low, high)`` of ``edges`` (the last
    bin closed); the fraction is NaN for an empty bin."""
    s, c = _paired(scores, correct)
    e = np.asarray(edges, np.float64)
    if e.ndim != 1 or len(e) < 2 or np.any(np.diff(e) <= 0):
        raise InputError(f"edges: expected increasing bin edges, got {list(edges)}")
    out = []
    for i, (low, high) in enumerate(zip(e[:-1], e[1:])):
        inside = (s >= low) & ((s < high) if i < len(e) - 2 else (s <= high))
        n = int(inside.sum())
        out.append((float(low), float(high), n, float(c[inside].mean()) if n else float("nan")))
    return out
