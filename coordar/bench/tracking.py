"""First-frame pose tracking, the paper's protocol: the first frame of a sequence is the only
reference (its object pose known); every later frame is estimated from it alone, independently
(no chaining, no temporal filter), and scored against its ground truth.

:func:`track_first_frame` runs an estimator over a sequence; :class:`TrackingResult` holds one
:class:`FrameResult` per estimated frame and :meth:`TrackingResult.summary` the scores (in
percent, the keys of :func:`coordar.metrics.summarize_errors`: ``auc_add`` and ``auc_adds`` over
0 to 10 cm, ``add_recall`` / ``adds_recall`` / ``add_or_adds_recall`` at 0.1 d). A frame the
estimator refuses (an estimation error, or no view because the object left the image) counts as
a miss at every threshold (error ``inf``).

Example::

    from coordar.estimator import PoseEstimator
    from coordar.bench.tracking import track_first_frame
    result = track_first_frame(PoseEstimator.from_pretrained(), frames[0], frames[1:],
                               [T_gt for each later frame], model_points, diameter_m)
    result.summary()["auc_add"]
"""

from __future__ import annotations

import time
from dataclasses import asdict, dataclass, field, replace
from typing import Callable, Sequence

import numpy as np

from coordar.errors import InputError
from coordar.geometry.transforms import rotation_angle, translation_distance
from coordar.metrics import evaluate_pose, summarize_errors
from coordar.references import ReferenceSet
from coordar.types import PoseEstimate, RGBDView
from coordar.validation import check_transform


@dataclass
class FrameResult:
    """One estimated frame (JSON-friendly; ``inf`` / NaN errors for a missed frame).

    Attributes:
        index: frame number in the sequence (the reference is frame 0).
        estimated: whether a pose came back.
        failure: why not, else None.
        add_m, adds_m: ADD and ADD-S errors (metres).
        add_over_diameter: ADD / object diameter.
        rot_err_deg, trans_err_mm: rotation (degrees) and translation (millimetres) errors.
        confidence: the estimate's confidence in [0, 1] (NaN when missed).
        angle_from_reference_deg: rotation of the object in this camera relative to the
            reference frame (ground truth), i.e. how far the view has moved.
        wall_ms: estimation wall time (milliseconds).
    """

    index: int
    estimated: bool
    failure: str | None
    add_m: float
    adds_m: float
    add_over_diameter: float
    rot_err_deg: float
    trans_err_mm: float
    confidence: float
    angle_from_reference_deg: float
    wall_ms: float


@dataclass
class TrackingResult:
    """Per-frame results of a tracked sequence and the object they refer to."""

    frames: list[FrameResult]
    diameter_m: float
    symmetric: bool = False
    estimates: list[PoseEstimate | None] = field(default_factory=list, repr=False)

    def summary(self) -> dict[str, float]:
        """Scores in percent over the estimated-or-missed frames (see the module docstring),
        plus ``frames``, ``missed``, ``mean_rot_err_deg`` / ``mean_trans_err_mm`` (over frames
        with a pose) and ``mean_wall_ms``."""
        if not self.frames:
            raise InputError("frames: the sequence has no frame after the reference")
        scores = summarize_errors(
            add_m=[f.add_m for f in self.frames], adds_m=[f.adds_m for f in self.frames],
            diameter_m=self.diameter_m, symmetric=self.symmetric)
        hit = [f for f in self.frames if f.estimated]
        scores.update({
            "frames": float(len(self.frames)),
            "missed": float(len(self.frames) - len(hit)),
            "mean_rot_err_deg": float(np.mean([f.rot_err_deg for f in hit])) if hit else None,
            "mean_trans_err_mm": float(np.mean([f.trans_err_mm for f in hit])) if hit else None,
            "mean_wall_ms": float(np.mean([f.wall_ms for f in hit])) if hit else None,
        })
        return scores

    def to_json(self) -> dict:
        """``{"summary": ..., "frames": [...]}`` with ``inf`` / NaN written as None."""
        def clean(v):
            return None if isinstance(v, float) and not np.isfinite(v) else v
        return {"summary": {k: clean(v) for k, v in self.summary().items()},
                "diameter_m": self.diameter_m, "symmetric": self.symmetric,
                "frames": [{k: clean(v) for k, v in asdict(f).items()} for f in self.frames]}


def track_first_frame(estimator, reference: RGBDView, queries: Sequence[RGBDView | None],
                      ground_truth: Sequence[np.ndarray], model_points: np.ndarray,
                      diameter_m: float, symmetric: bool = False,
                      progress: Callable[[FrameResult], None] | None = None) -> TrackingResult:
    """Estimate every later frame of a sequence from its first frame.

    Args:
        estimator: anything with ``estimate(query, references) -> PoseEstimate`` (e.g.
            :class:`coordar.estimator.PoseEstimator`); ``references`` is a
            :class:`~coordar.references.ReferenceSet` of the first frame, a sequence of views.
        reference: frame 0, with its known ``T_cam_obj``.
        queries: frames 1..N-1; None for a frame with no usable view (counted as a miss). Any
            ``T_cam_obj`` they carry is removed before the estimator sees them.
        ground_truth: the 4x4 ``T_cam_obj`` of each query frame (metres).
        model_points: (M, 3) object-frame points for ADD / ADD-S (metrics only).
        diameter_m: object diameter (metres). symmetric: ADD-S in ADD(-S).
        progress: called with each finished :class:`FrameResult`.

    Returns:
        :class:`TrackingResult`, frames numbered 1..N-1.
    """
    if not isinstance(reference, RGBDView) or reference.T_cam_obj is None:
        raise InputError("reference: expected an RGBDView with its known T_cam_obj")
    if len(queries) != len(ground_truth):
        raise InputError(f"ground_truth: {len(ground_truth)} poses for {len(queries)} frames")
    T_ref_obj = reference.T_cam_obj
    # the reference's own work (crops, fused surface, virtual views) made once for every frame
    references = ReferenceSet([reference])
    frames: list[FrameResult] = []
    estimates: list[PoseEstimate | None] = []
    for i, (query, T_gt) in enumerate(zip(queries, ground_truth), start=1):
        T_gt = check_transform(T_gt, f"ground_truth[{i - 1}]")
        # how far the view moved: rotation between the object's pose in the two cameras
        angle = float(np.rad2deg(rotation_angle(T_ref_obj, T_gt)))
        t0 = time.perf_counter()
        estimate, failure = None, None
        if query is None:
            failure = "not_visible"
        else:
            try:
                estimate = estimator.estimate(replace(query, T_cam_obj=None), references)
            except ValueError as exc:  # the project's estimation errors are ValueErrors
                failure = f"{type(exc).__name__}: {exc}"
        wall_ms = 1e3 * (time.perf_counter() - t0)
        T_est = None if estimate is None else estimate.T_cam_obj
        err = evaluate_pose(T_est, T_gt, model_points, diameter_m, symmetric=bool(symmetric))
        frames.append(FrameResult(
            index=i, estimated=estimate is not None, failure=failure,
            add_m=float(err.add_m), adds_m=float(err.adds_m),
            add_over_diameter=float(err.add_m / diameter_m),
            rot_err_deg=float("nan") if T_est is None
            else float(np.rad2deg(rotation_angle(T_est, T_gt))),
            trans_err_mm=float("nan") if T_est is None
            else 1e3 * translation_distance(T_est, T_gt),
            confidence=float("nan") if estimate is None else float(estimate.confidence),
            angle_from_reference_deg=angle, wall_ms=wall_ms))
        estimates.append(estimate)
        if progress is not None:
            progress(frames[-1])
    return TrackingResult(frames=frames, diameter_m=float(diameter_m), symmetric=bool(symmetric),
                          estimates=estimates)

