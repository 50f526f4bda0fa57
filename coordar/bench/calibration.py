"""Calibrating the estimate's scores on development records: when is a pose right?

A benchmark record (one case and method row of ``coordar bench``'s ``cases.jsonl``) is *right*
when its ADD(-S) is below 0.1 x the object diameter (ADD-S for objects flagged symmetric), the
benchmark's own criterion. The scores a user sees on every :class:`coordar.types.PoseEstimate`
are its ``confidence`` and its ``margin`` (both in [0, 1]); :data:`SCORES` names the ones
calibrated here, their product among them.

- :func:`reliability` is the reliability table of a score: per bin, how many estimates fell in
  it and which fraction of them was right.
- :func:`precision_threshold` is the lowest threshold whose accepted set (score >= threshold)
  is right at least ``precision`` of the time, with the coverage it keeps (the fraction of all
  estimates accepted) and a Wilson lower bound on the precision measured.
- :func:`two_threshold_rule` is the same search for the rule "confidence >= a and
  margin >= b".

Everything here is a pure function of plain lists; :func:`labelled` turns bench records into
them. No estimator runs; rerunning a calibration on new records takes seconds.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Iterable, Sequence

import numpy as np

from coordar.bench.report import errors_from_record, latest_records
from coordar.errors import InputError
from coordar.metrics.confidence import accuracy_by_confidence, auroc
from coordar.metrics.thresholds import ADD_RECALL_FRACTION

#: The scores calibrated: the estimate's fields and their product.
SCORES = ("confidence", "margin", "confidence*margin")
#: Reliability bins of :func:`reliability` (scores are in [0, 1]).
RELIABILITY_EDGES = tuple(np.round(np.linspace(0.0, 1.0, 11), 10))
#: z of the one-sided 95 % Wilson lower bound.
_Z95 = 1.6448536269514722


@dataclass(frozen=True)
class ReliabilityBin:
    """One bin ``[low, high)`` of a score (the last bin closed): ``n`` estimates in it, of which
    ``fraction_right`` were right (NaN when empty)."""

    low: float
    high: float
    n: int
    fraction_right: float


@dataclass(frozen=True)
class Threshold:
    """The outcome of a threshold search.

    Attributes:
        threshold: the lowest score accepted (``score >= threshold``), or None when no
            threshold reaches the asked precision.
        precision: the fraction right among the accepted (NaN when none is accepted).
        precision_lower95: one-sided 95 % Wilson lower bound of ``precision``.
        coverage: the fraction of all estimates accepted, in [0, 1].
        n_accepted: estimates accepted.
        n: estimates in all.
        target: the precision asked for.
        min_margin: for a two-threshold rule (:func:`two_threshold_rule`), the lowest margin
            accepted besides ``threshold`` on the confidence; None for one score.
    """

    threshold: float | None
    precision: float
    precision_lower95: float
    coverage: float
    n_accepted: int
    n: int
    target: float
    min_margin: float | None = None

    def as_dict(self) -> dict:
        return {k: _json_float(v) for k, v in self.__dict__.items()}


def _json_float(v):
    if isinstance(v, float) and not math.isfinite(v):
        return None
    return v


# -- inputs -------------------------------------------------------------------------------------
def _paired(scores: Sequence[float], right: Sequence[bool], name: str = "scores"
            ) -> tuple[np.ndarray, np.ndarray]:
    s = np.asarray(scores, np.float64).ravel()
    c = np.asarray(right, dtype=object).ravel()
    if s.shape != c.shape:
        raise InputError(f"{name} and right: expected the same length, got {s.size} and {c.size}")
    if s.size == 0:
        raise InputError(f"{name}: expected at least one estimate")
    if not np.isfinite(s).all():
        raise InputError(f"{name}: expected finite values")
    if not all(isinstance(x, (bool, np.bool_)) for x in c):
        raise InputError("right: expected booleans (True when the estimate is right)")
    return s, c.astype(bool)


def _check_precision(precision: float) -> float:
    if not (isinstance(precision, (int, float)) and 0.0 < precision <= 1.0):
        raise InputError(f"precision: expected a fraction in (0, 1], got {precision!r}")
    return float(precision)


def is_right(record: dict) -> bool:
    """A bench record's estimate is right: ADD(-S) < 0.1 x diameter (a miss is wrong)."""
    if not record.get("ok"):
        return False
    e = errors_from_record(record)
    return bool(e.add_or_adds_m < ADD_RECALL_FRACTION * e.diameter_m)


def score_of(record: dict, score: str) -> float:
    """The score ``score`` (one of :data:`SCORES`) of a bench record, clipped to [0, 1]; NaN
    when the record lacks it."""
    if score not in SCORES:
        raise InputError(f"score: expected one of {', '.join(SCORES)}, got {score!r}")
    parts = score.split("*")
    value = 1.0
    for part in parts:
        v = record.get(part)
        if v is None or not math.isfinite(float(v)):
            return float("nan")
        value *= min(max(float(v), 0.0), 1.0)
    return value


def labelled(records: Iterable[dict], method: str, refs: int | None = None,
             selector: str | None = None) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """The scores (:data:`SCORES`, each (N,)) and the rightness (N,) bool of the bench records
    of one method row (``refs`` and ``selector`` when given; the oracle selector is never a
    row to calibrate). Records without an estimate are left out: the estimator raised, so
    there is no score to threshold. Records whose confidence or margin is missing are left out.
    """
    chosen = [r for r in latest_records(records)
              if r["method"] == method and r.get("ok") and r["selector"] != "oracle"
              and (refs is None or r["refs"] == refs)
              and (selector is None or r["selector"] == selector)]
    values = {s: np.array([score_of(r, s) for r in chosen], np.float64) for s in SCORES}
    keep = np.all([np.isfinite(v) for v in values.values()], axis=0) if chosen else np.zeros(0,
                                                                                          bool)
    right = np.array([is_right(r) for r in chosen], bool)
    return {s: v[keep] for s, v in values.items()}, right[keep]


# -- the calibration ----------------------------------------------------------------------------
def reliability(scores: Sequence[float], right: Sequence[bool],
                edges: Sequence[float] = RELIABILITY_EDGES) -> list[ReliabilityBin]:
    """The reliability table: per bin ``[low, high)`` of ``edges`` (the last one closed), the
    number of estimates (N,) whose score falls in it and the fraction of those right."""
    s, c = _paired(scores, right)
    return [ReliabilityBin(lo, hi, n, acc)
            for lo, hi, n, acc in accuracy_by_confidence(s, c, edges)]


def wilson_lower(k: int, n: int, z: float = _Z95) -> float:
    """One-sided lower bound of a proportion ``k`` of ``n`` (Wilson score interval); NaN for
    ``n`` = 0."""
    if n < 0 or not 0 <= k <= n:
        raise InputError(f"k, n: expected 0 <= k <= n, got k={k}, n={n}")
    if n == 0:
        return float("nan")
    p = k / n
    centre = p + z * z / (2 * n)
    spread = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n))
    return max(0.0, (centre - spread) / (1 + z * z / n))


def _search(s: np.ndarray, c: np.ndarray, precision: float, bound: bool = False
            ) -> tuple[float | None, int, int]:
    """Lowest threshold among the scores whose accepted set reaches ``precision`` (its Wilson
    lower bound with ``bound``): (threshold, accepted, right among them); (None, 0, 0) when
    none does."""
    order = np.argsort(-s, kind="stable")
    s_sorted, c_sorted = s[order], c[order]
    # The accepted set of threshold t is every score >= t: take the last index of each run
    # of equal scores, so ties are accepted or refused together.
    last = np.r_[s_sorted[1:] != s_sorted[:-1], True]
    kept = np.arange(1, len(s) + 1)[last]
    hits = np.cumsum(c_sorted)[last]
    if bound:
        ok = np.array([wilson_lower(int(h), int(k)) >= precision - 1e-12
                       for h, k in zip(hits, kept)], bool)
    else:
        ok = hits >= precision * kept - 1e-12
    if not ok.any():
        return None, 0, 0
    i = int(np.nonzero(ok)[0][-1])
    return float(s_sorted[last][i]), int(kept[i]), int(hits[i])


def precision_threshold(scores: Sequence[float], right: Sequence[bool],
                        precision: float = 0.95, bound: bool = False) -> Threshold:
    """The lowest threshold ``t`` on ``scores`` (N,) such that the estimates with
    ``score >= t`` are right (``right`` (N,) bool) at least ``precision`` of the time; the
    one that keeps the most estimates among those that reach it.

    With ``bound``, the one-sided 95 % Wilson lower bound of the accepted set's precision must
    reach ``precision`` (a stricter rule that allows for how few estimates were counted).
    Candidate thresholds are the observed scores (between two of them nothing changes).
    Returns a :class:`Threshold` (``threshold`` None, coverage 0 when even the single best
    score is not precise enough).
    """
    target = _check_precision(precision)
    s, c = _paired(scores, right)
    t, kept, hits = _search(s, c, target, bound)
    return _result(t, kept, hits, len(s), target)


def two_threshold_rule(confidence: Sequence[float], margin: Sequence[float],
                       right: Sequence[bool], precision: float = 0.95,
                       bound: bool = False) -> Threshold:
    """The rule ``confidence >= a and margin >= b`` with the most coverage whose accepted
    estimates are right at least ``precision`` of the time (``a`` in ``threshold``, ``b`` in
    ``min_margin``; ``bound`` as in :func:`precision_threshold`); candidate ``a`` and ``b``
    are the observed values. O(N^2 log N)."""
    target = _check_precision(precision)
    conf, c = _paired(confidence, right, "confidence")
    marg, _ = _paired(margin, right, "margin")
    best = (None, None, 0, 0)
    for a in np.unique(conf):
        inside = conf >= a
        b, kept, hits = _search(marg[inside], c[inside], target, bound)
        if b is not None and kept > best[2]:
            best = (float(a), b, kept, hits)
    a, b, kept, hits = best
    out = _result(a, kept, hits, len(conf), target)
    return Threshold(**{**out.__dict__, "min_margin": b})


def _result(threshold: float | None, kept: int, hits: int, n: int, target: float) -> Threshold:
    return Threshold(threshold=threshold,
                     precision=hits / kept if kept else float("nan"),
                     precision_lower95=wilson_lower(hits, kept),
                     coverage=kept / n, n_accepted=kept, n=n, target=target)


def score_summary(scores: dict[str, np.ndarray], right: np.ndarray, precision: float = 0.95,
                  bound: bool = False) -> dict[str, dict]:
    """Per score of ``scores`` (name -> (N,)): its AUROC as a test of ``right`` (N,), its
    reliability table and its :func:`precision_threshold`; and ``"confidence&margin"``, the
    :func:`two_threshold_rule` (when both fields are there). JSON-ready."""
    out: dict[str, dict] = {}
    for name, s in scores.items():
        out[name] = {
            "auroc": _json_float(auroc(s, right)),
            "bins": [[b.low, b.high, b.n, _json_float(b.fraction_right)]
                     for b in reliability(s, right)],
            "threshold": precision_threshold(s, right, precision, bound).as_dict()}
    if "confidence" in scores and "margin" in scores:
        out["confidence&margin"] = {"threshold": two_threshold_rule(
            scores["confidence"], scores["margin"], right, precision, bound).as_dict()}
    return out
