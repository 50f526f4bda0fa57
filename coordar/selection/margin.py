"""The estimate's margin: how clearly the chosen hypothesis beats the best different answer.

A near-symmetric object seen from a side that does not tell its way round is explained about
as well by a pose turned the other way: the selector's choice is then a close call. Most wrong
estimates are such close calls, so ``confidence x margin`` tells right from wrong better than
the confidence alone (``PoseEstimate.margin``).
"""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError
from coordar.selection.config import SelectionConfig
from coordar.types import Hypothesis


def selection_margin(hypotheses: list[Hypothesis], best: int, points_obj: np.ndarray,
                     diameter: float, config: SelectionConfig = SelectionConfig()) -> float:
    """How clearly the chosen hypothesis beats every different answer, in [0, 1].

    ``1 - s_alt / s_best``: ``s_best`` is the chosen hypothesis's selection score and
    ``s_alt`` the best score among the hypotheses whose pose is a different answer (it moves
    ``points_obj`` more than ``config.margin_add_d`` x ``diameter`` on average from where the
    chosen pose puts them). 1 when there is no different answer; near 0 when one explains the
    views as well.

    Args:
        hypotheses: the scored hypotheses (``Hypothesis.score`` set by
            :func:`coordar.selection.select`: non-negative, higher better).
        best: index of the chosen one. points_obj: (N, 3) object-frame points, metres (the
            references' fused surface). diameter: object diameter, metres.
        config: ``margin_add_d`` and ``margin_points``.
    """
    from coordar.metrics.pose_error import add

    if not 0 <= best < len(hypotheses):
        raise InputError(f"best: index {best} is outside the {len(hypotheses)} hypotheses")
    scores = np.array([h.score for h in hypotheses], np.float64)
    if not np.all(np.isfinite(scores)) or np.any(scores < 0):
        raise InputError("hypotheses: the margin needs finite, non-negative selection scores "
                         "(score them with select() first)")
    if len(points_obj) == 0 or scores[best] <= 0:
        return 0.0
    # a mean distance over about margin_points of the points tells 0.1 d as well as all of them
    points_obj = np.asarray(points_obj)[::max(1, len(points_obj) // config.margin_points)]
    T_best = hypotheses[best].T_cam_obj
    different = [s for h, s in zip(hypotheses, scores)
                 if add(h.T_cam_obj[:3, :3], h.T_cam_obj[:3, 3], T_best[:3, :3], T_best[:3, 3],
                        points_obj) > config.margin_add_d * diameter]
    if not different:
        return 1.0
    return float(np.clip(1.0 - max(different) / scores[best], 0.0, 1.0))
