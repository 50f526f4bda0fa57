"""Choosing among pose hypotheses (pipeline step 5): :func:`select` scores every hypothesis and
keeps the best.

The selectors (:data:`SELECTORS`):

- ``fused+color`` (the default): what the views can contradict, point by point: free space in
  the query and in the references, colours with the shading divided out, weighted by how
  textured the object is, support and surface fit (:mod:`coordar.selection.fused_color`);
- ``fused``: the references' points fused into one cloud of the object's surface and rendered
  through the hypothesis: silhouette IoU with the query mask x depth agreement
  (:mod:`coordar.selection.consistency`; also the ICP gate and the estimate's confidence);
- ``miou``, the paper's: each reference's points re-projected through the hypothesis, mean
  mask IoU (:mod:`coordar.selection.miou`);
- ``confidence``: token confidence x RANSAC inlier ratio, and ``miou+confidence``.

One module per idea: ``config`` (:class:`~coordar.selection.config.SelectionConfig`, every
tolerance, in units of the diameter), ``surface`` (the references' surface in the object frame,
fused), ``render`` (points splatted through a pose), ``free_space``, ``shading``, ``color``,
``consistency``, ``miou``, ``fused_color``, ``margin`` (how clearly the choice beats the best
different answer) and ``multiview`` (a choice among world poses scored in several views of a
static object). Choosing with the ground truth (the oracle) is the benchmark's:
:mod:`coordar.bench.oracles`.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Callable

import numpy as np

from coordar.errors import InputError
from coordar.selection.config import SelectionConfig
from coordar.selection.consistency import fused_scores
from coordar.selection.fused_color import FusedColorScorer
from coordar.selection.miou import miou_scores
from coordar.selection.surface import FusedSurface
from coordar.types import Hypothesis, RGBDView

SELECTORS = ("miou", "fused", "fused+color", "confidence", "miou+confidence")


def check_selector(selector: str, name: str = "selector") -> str:
    """``selector`` if it is one of :data:`SELECTORS`, else an :class:`InputError` naming
    ``name`` (and, for ``oracle``, where the evaluation-only oracle lives)."""
    if selector not in SELECTORS:
        hint = (" (the oracle needs the ground truth: it is the benchmark's, "
                "coordar.bench.oracles.oracle_select)" if selector == "oracle" else "")
        raise InputError(f"{name}: unknown {selector!r}, choose one of {SELECTORS}{hint}")
    return selector


def confidence_scores(hypotheses: list[Hypothesis]) -> np.ndarray:
    """(H,) token confidence x inlier ratio (token confidence counts 1 when unavailable)."""
    return np.array([(1.0 if math.isnan(h.token_confidence) else h.token_confidence)
                     * h.inlier_ratio for h in hypotheses])


def scorer(query: RGBDView, references: list[RGBDView], selector: str = "miou",
           surface: FusedSurface | None = None,
           config: SelectionConfig = SelectionConfig(), diameter: float | None = None
           ) -> Callable[[list[Hypothesis]], int]:
    """What :func:`select` does, as a function of the hypotheses alone: the work that depends on
    the views only is done once, here, so a staged search scores several batches for the price
    of one set-up. Calling it scores a batch in place (``Hypothesis.score``) and returns the
    index of its best.

    Args:
        query: the query view (full frame, its mask and depth).
        references: all reference views (posed).
        selector: one of :data:`SELECTORS`.
        surface: the :class:`~coordar.selection.surface.FusedSurface` of ``references``
            when the caller has it (``fused`` and ``fused+color`` use it).
        config: the selectors' tolerances.
        diameter: the query's estimated diameter (metres) when the caller has it (``fused``
            and ``fused+color``).

    Raises:
        InputError: an unknown selector; calling it with no hypotheses.
    """
    check_selector(selector)
    # built on the first batch: a caller left with one hypothesis scores none
    fused_color = functools.cache(
        lambda: FusedColorScorer(query, references, surface, config, diameter))

    def scores(hypotheses: list[Hypothesis]) -> np.ndarray:
        if selector == "fused+color":
            return fused_color()(hypotheses)
        if selector == "fused":
            return fused_scores(hypotheses, query, references,
                                None if surface is None else surface.cloud, config, diameter)
        if selector == "confidence":
            return confidence_scores(hypotheses)
        miou = miou_scores(hypotheses, query, references, config)
        if selector == "miou":
            return miou
        floor = config.miou_confidence_floor  # miou+confidence
        return miou * (floor + (1.0 - floor) * confidence_scores(hypotheses))

    def score(hypotheses: list[Hypothesis]) -> int:
        if not hypotheses:
            raise InputError("hypotheses: empty")
        values = scores(hypotheses)
        for h, s in zip(hypotheses, values):
            h.score = float(s)
        return int(np.argmax(values))

    return score


def select(hypotheses: list[Hypothesis], query: RGBDView, references: list[RGBDView],
           selector: str = "miou", surface: FusedSurface | None = None,
           config: SelectionConfig = SelectionConfig(), diameter: float | None = None) -> int:
    """Score every hypothesis in place (``Hypothesis.score``) and return the index of the best.

    Args:
        hypotheses: one per usable reference (and virtual view, and flip).
        query, references, selector, surface, config, diameter: as in :func:`scorer`.

    Raises:
        InputError: an unknown selector or no hypotheses.
    """
    return scorer(query, references, selector, surface, config, diameter)(hypotheses)
