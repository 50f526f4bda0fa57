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
