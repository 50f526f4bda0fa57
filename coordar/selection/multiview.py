"""Choosing a pose from several views of a static object: each candidate scored in every view.

One view of a near-symmetric object often scores a pose and its half-turned twin about alike
(the estimate's margin is then near 0); a view from elsewhere tells them apart. So, given the
views taken so far (each with its camera pose in the world) and candidate object poses in the
world (e.g. the best hypotheses of each view's estimate), :func:`choose_across_views` scores
every candidate in every view with the estimator's own selector
(:func:`coordar.selection.select`) and keeps the best mean.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordar.errors import InputError
from coordar.geometry.roc import estimate_diameter
from coordar.geometry.transforms import invert
from coordar.selection import check_selector, select
from coordar.selection.config import SelectionConfig
from coordar.selection.consistency import fused_scores
from coordar.selection.margin import selection_margin
from coordar.selection.surface import FusedSurface
from coordar.types import Hypothesis, RGBDView
from coordar.validation import check_transform


@dataclass(frozen=True)
class MultiViewChoice:
    """The answer of :func:`choose_across_views`.

    Attributes:
        best: index of the chosen candidate.
        scores: (V, C) the selector's score of candidate c in view v (non-negative).
        mean_scores: (C,) their mean over the views, the ranking.
        confidence: in [0, 1], the chosen pose's geometric consistency
            (``coordar.selection.consistency``, what ``PoseEstimate.confidence`` reports for
            one view), averaged over the views.
        margin: in [0, 1], :func:`~coordar.selection.margin.selection_margin` of the mean
            scores: how clearly the choice beats the best candidate that is a different answer
            (more than ``config.margin_add_d`` x the diameter away), over all the views.
    """

    best: int
    scores: np.ndarray
    mean_scores: np.ndarray
    confidence: float
    margin: float


def choose_across_views(views: list[RGBDView], T_world_obj: np.ndarray,
                        references: list[RGBDView], selector: str = "fused+color",
                        config: SelectionConfig = SelectionConfig(),
                        surface: FusedSurface | None = None
                        ) -> MultiViewChoice:
    """Score every candidate world pose in every view and choose the best mean score.

    Candidate c is put in view v's camera as ``inv(views[v].T_world_cam) @ T_world_obj[c]``
    and scored there by :func:`coordar.selection.select` with ``selector`` against the
    references (the object must not have moved between the views).

    Args:
        views: V >= 1 query views of the object, each with its mask, depth and camera pose
            ``T_world_cam`` (4x4, metres).
        T_world_obj: (C, 4, 4) candidate object poses in the world, C >= 1 (metres).
        references: the posed reference views (``T_cam_obj`` set) the estimates were made from.
        selector: one of :data:`coordar.selection.SELECTORS`, the estimator's.
        config: the selectors' tolerances, the estimator's.
        surface: the references' :class:`~coordar.selection.surface.FusedSurface` when the
            caller has it; made here otherwise.

    Returns:
        the :class:`MultiViewChoice`.

    Raises:
        InputError: no views, a view without ``T_world_cam``, no or malformed candidates, no
            posed references, an unknown selector.
    """
    check_selector(selector)
    views = list(views)
    if not views:
        raise InputError("views: need at least one view")
    for v, view in enumerate(views):
        if not isinstance(view, RGBDView) or view.T_world_cam is None:
            raise InputError(f"views[{v}]: expected an RGBDView with T_world_cam set")
    T_world_obj = np.asarray(T_world_obj, np.float64)
    if T_world_obj.ndim != 3 or T_world_obj.shape[1:] != (4, 4) or len(T_world_obj) == 0:
        raise InputError(f"T_world_obj: expected (C, 4, 4) with C >= 1, got shape "
                         f"{T_world_obj.shape}")
    for c, T in enumerate(T_world_obj):
        check_transform(T, f"T_world_obj[{c}]")
    references = list(references)
    if not references or any(r.T_cam_obj is None for r in references):
        raise InputError("references: need at least one view, each with its T_cam_obj")
    if surface is None:
        surface = FusedSurface(references, config)
    scores = np.zeros((len(views), len(T_world_obj)))                     # (V, C)
    for v, view in enumerate(views):
        T_cam_obj = np.einsum("ij,cjk->cik", invert(view.T_world_cam), T_world_obj)  # (C, 4, 4)
        hypotheses = [Hypothesis(T, -1, 1.0, 1.0) for T in T_cam_obj]
        select(hypotheses, view, references, selector, surface, config)
        scores[v] = [max(h.score, 0.0) for h in hypotheses]
    mean_scores = scores.mean(axis=0)                                     # (C,)
    best = int(np.argmax(mean_scores))
    confidence = float(np.mean([
        fused_scores([Hypothesis(invert(view.T_world_cam) @ T_world_obj[best], -1, 1.0, 1.0)],
                     view, references, cloud=surface.cloud, config=config)[0] for view in views]))
    # the margin compares poses by their mean point distance, the same in any common frame
    ranked = [Hypothesis(T, -1, 1.0, 1.0, score=float(s))
              for T, s in zip(T_world_obj, mean_scores)]
    diameter = float(np.mean([estimate_diameter(view.depth, view.mask, view.K)
                              for view in views]))
    margin = selection_margin(ranked, best, surface.cloud, diameter, config)
    return MultiViewChoice(best=best, scores=scores, mean_scores=mean_scores,
                           confidence=float(np.clip(confidence, 0.0, 1.0)), margin=margin)
