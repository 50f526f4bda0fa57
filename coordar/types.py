"""The public data types: :class:`RGBDView` in, :class:`PoseEstimate` out."""

from __future__ import annotations

import os
from dataclasses import dataclass, field

import numpy as np

from coordar.errors import InputError
from coordar.validation import (
    check_depth, check_intrinsics, check_mask, check_rgb, check_transform,
)


@dataclass(frozen=True)
class RGBDView:
    """One RGB-D observation of an object.

    Attributes:
        rgb: HxWx3 uint8.
        depth: HxW float32 z-depth in metres, 0 = invalid.
        mask: HxW bool, the object's visible pixels.
        K: 3x3 float64 intrinsics in pixels (OpenCV convention).
        T_cam_obj: 4x4 object pose in this camera (known for references; None for queries).
        T_world_cam: 4x4 camera pose in the world (optional).
    """

    rgb: np.ndarray
    depth: np.ndarray
    mask: np.ndarray
    K: np.ndarray
    T_cam_obj: np.ndarray | None = None
    T_world_cam: np.ndarray | None = None

    def __post_init__(self) -> None:
        rgb = check_rgb(self.rgb)
        depth = check_depth(self.depth)
        if depth.shape != rgb.shape[:2]:
            raise InputError(f"depth: shape {depth.shape} does not match rgb {rgb.shape[:2]}")
        mask = check_mask(self.mask, shape=depth.shape)
        if not (mask & (depth > 0)).any():
            raise InputError("depth: no valid depth inside the mask")
        object.__setattr__(self, "rgb", rgb)
        object.__setattr__(self, "depth", depth)
        object.__setattr__(self, "mask", mask)
        object.__setattr__(self, "K", check_intrinsics(self.K))
        if self.T_cam_obj is not None:
            object.__setattr__(self, "T_cam_obj", check_transform(self.T_cam_obj, "T_cam_obj"))
        if self.T_world_cam is not None:
            object.__setattr__(
                self, "T_world_cam", check_transform(self.T_world_cam, "T_world_cam"))

    @property
    def shape(self) -> tuple[int, int]:
        """(H, W) in pixels."""
        return self.depth.shape

    def save(self, path: str | os.PathLike) -> None:
        """Write an ``.npz`` with the keys rgb, depth, mask, K and, when set, T_cam_obj and
        T_world_cam."""
        arrays = {"rgb": self.rgb, "depth": self.depth, "mask": self.mask, "K": self.K}
        if self.T_cam_obj is not None:
            arrays["T_cam_obj"] = self.T_cam_obj
        if self.T_world_cam is not None:
            arrays["T_world_cam"] = self.T_world_cam
        np.savez_compressed(path, **arrays)

    @staticmethod
    def load(path: str | os.PathLike) -> "RGBDView":
        """Read a view written by :meth:`save` (or by hand with the same keys)."""
        if not os.path.exists(path):
            raise InputError(f"path: no such file {path}")
        with np.load(path, allow_pickle=False) as data:
            missing = {"rgb", "depth", "mask", "K"} - set(data.files)
            if missing:
                raise InputError(f"{path}: missing keys {sorted(missing)}")
            return RGBDView(
                rgb=data["rgb"], depth=data["depth"], mask=data["mask"], K=data["K"],
                T_cam_obj=data["T_cam_obj"] if "T_cam_obj" in data.files else None,
                T_world_cam=data["T_world_cam"] if "T_world_cam" in data.files else None,
            )


@dataclass
class Hypothesis:
    """One pose hypothesis, made from one reference.

    Attributes:
        T_cam_obj: 4x4 query-camera object pose.
        reference_index: which reference produced it.
        inlier_ratio: RANSAC inlier fraction in [0, 1].
        token_confidence: mean max-probability of the generated tokens in [0, 1].
        score: the selector's score (higher is better); NaN before selection.
        roc_map: the predicted query ROC map (R x R x 3, crop resolution) or None.
        view: 0 when made from the reference itself, k >= 1 from its k-th virtual view
            (``coordar.views.virtual``).
        flip: 0 as solved, k >= 1 turned half-way round the k-th axis of
            ``coordar.pose.flips.FLIP_AXES`` (1-3: the principal axes of the references'
            surface) and ICP-refined (``coordar.pose.flips``).
    """

    T_cam_obj: np.ndarray
    reference_index: int
    inlier_ratio: float
    token_confidence: float
    score: float = float("nan")
    roc_map: np.ndarray | None = None
    view: int = 0
    flip: int = 0


@dataclass
class PoseEstimate:
    """The estimator's answer for one query.

    Attributes:
        T_cam_obj: 4x4 object pose in the query camera (metres).
        reference_index: the reference the chosen hypothesis came from.
        confidence: in [0, 1], how well the pose explains the query: the references' fused
            points rendered through it, silhouette IoU with the query mask x the fraction of
            overlapping pixels whose depth agrees (see ``coordar.selection.consistency``).
        inlier_ratio: RANSAC inlier fraction of the chosen hypothesis.
        margin: in [0, 1], how clearly the chosen pose beats the best-scored hypothesis that
            is a different answer (``coordar.selection.margin``): near 0 when a pose
            turned another way explains the views as well (a near-symmetric object); 1 when no
            other answer was on offer.
            ``confidence * margin`` tells right from wrong better than the confidence alone.
        roc_map: predicted query ROC map of the chosen hypothesis (crop resolution), or None.
        timing_ms: wall time per stage in milliseconds.
        hypotheses: every hypothesis with its selection score (one per usable reference, and
            per virtual view and symmetry flip: ``Hypothesis.view``, ``Hypothesis.flip``).
        skipped: reasons for references that gave no hypothesis, by reference index.
    """

    T_cam_obj: np.ndarray
    reference_index: int
    confidence: float
    inlier_ratio: float
    margin: float = 1.0
    roc_map: np.ndarray | None = None
    timing_ms: dict[str, float] = field(default_factory=dict)
    hypotheses: list[Hypothesis] = field(default_factory=list)
    skipped: dict[int, str] = field(default_factory=dict)


@dataclass(frozen=True)
class LookAgainPolicy:
    """When an estimate is sure enough to act on (grasp), and when to look again instead.

    An estimate is accepted when its ``confidence``, its ``margin`` and their product reach
    every threshold here; a refused one asks for another view (another camera pose, more
    references). ``LookAgainPolicy()`` accepts everything; :meth:`calibrated` gives the
    measured rule for the number of references used:

    - one reference (:data:`LOOK_AGAIN_ONE_REFERENCE`): ``confidence x margin >= 0.58``. With
      one view neither score alone tells right from wrong well enough, and their product does;
    - several references (:data:`LOOK_AGAIN_SEVERAL_REFERENCES`): ``confidence >= 0.49``.

    Measured with the ``default`` preset on development sets (200 estimates per row: 100
    training objects and 100 procedural training shapes, never the test split; right =
    ADD(-S) < 0.1 d), each threshold about the lowest whose accepted estimates are right at
    least 95 % of the time by the one-sided 95 % Wilson lower bound, in steps of 0.01; the
    AUROCs, precisions and coverages are in docs/results.md ("Confidence calibration").
    Held-out objects score lower, so the rule refuses more of their right estimates.

    Re-derive them after a change to the estimator: run ``coordar bench --dev`` on the
    development sets and ``scripts/calibrate_confidence.py ... --bound`` on its output folders
    (it prints each score's threshold at the stated precision, and these policies' own
    precision and coverage on the same records).

    Attributes:
        min_confidence: lowest ``PoseEstimate.confidence`` accepted, in [0, 1].
        min_margin: lowest ``PoseEstimate.margin`` accepted, in [0, 1].
        min_product: lowest ``confidence * margin`` accepted, in [0, 1].
    """

    min_confidence: float = 0.0
    min_margin: float = 0.0
    min_product: float = 0.0

    def __post_init__(self) -> None:
        for name in ("min_confidence", "min_margin", "min_product"):
            value = getattr(self, name)
            if not (isinstance(value, (int, float)) and 0.0 <= value <= 1.0):
                raise InputError(f"{name}: expected a value in [0, 1], got {value!r}")

    @staticmethod
    def accept_all() -> "LookAgainPolicy":
        """The policy that accepts every estimate (no thresholds): acting on what comes."""
        return LookAgainPolicy(min_confidence=0.0, min_margin=0.0, min_product=0.0)

    @staticmethod
    def calibrated(references: int) -> "LookAgainPolicy":
        """The calibrated policy for estimates made from ``references`` reference views (>= 1):
        :data:`LOOK_AGAIN_ONE_REFERENCE` or :data:`LOOK_AGAIN_SEVERAL_REFERENCES`."""
        if not (isinstance(references, (int, np.integer)) and references >= 1):
            raise InputError(f"references: expected an int >= 1, got {references!r}")
        return LOOK_AGAIN_ONE_REFERENCE if references == 1 else LOOK_AGAIN_SEVERAL_REFERENCES

    @staticmethod
    def score(estimate: PoseEstimate) -> float:
        """``confidence * margin`` of ``estimate`` (NaN scores count as 0): the ranking of
        accepted looks."""
        c, m = float(estimate.confidence), float(estimate.margin)
        return 0.0 if not (np.isfinite(c) and np.isfinite(m)) else max(c, 0.0) * max(m, 0.0)

    def accepts_scores(self, confidence: float, margin: float) -> bool:
        """True when a ``confidence`` and a ``margin`` (floats in [0, 1]) pass every threshold;
        NaN never passes."""
        c, m = float(confidence), float(margin)
        return bool(c >= self.min_confidence and m >= self.min_margin
                    and c * m >= self.min_product)

    def accepts(self, estimate: PoseEstimate) -> bool:
        """True when ``estimate`` is sure enough to act on."""
        return self.accepts_scores(estimate.confidence, estimate.margin)

    def why_not(self, estimate: PoseEstimate) -> str | None:
        """None when ``estimate`` is accepted, else which threshold it misses, in words."""
        c, m = float(estimate.confidence), float(estimate.margin)
        misses = []
        if not c >= self.min_confidence:
            misses.append(f"confidence {c:.3f} < {self.min_confidence:g}")
        if not m >= self.min_margin:
            misses.append(f"margin {m:.3f} < {self.min_margin:g}")
        if not c * m >= self.min_product:
            misses.append(f"confidence x margin {c * m:.3f} < {self.min_product:g}")
        return "; ".join(misses) or None

    def describe(self) -> str:
        """The rule in words, e.g. ``confidence x margin >= 0.3``."""
        parts = [f"{name} >= {value:g}" for name, value in (
            ("confidence", self.min_confidence), ("margin", self.min_margin),
            ("confidence x margin", self.min_product)) if value > 0]
        return " and ".join(parts) or "accept all"

    def as_dict(self) -> dict:
        return {"min_confidence": self.min_confidence, "min_margin": self.min_margin,
                "min_product": self.min_product}


#: The calibrated policy for one reference view (see :class:`LookAgainPolicy`).
LOOK_AGAIN_ONE_REFERENCE = LookAgainPolicy(min_product=0.58)
#: The calibrated policy for several reference views (see :class:`LookAgainPolicy`).
LOOK_AGAIN_SEVERAL_REFERENCES = LookAgainPolicy(min_confidence=0.49)
