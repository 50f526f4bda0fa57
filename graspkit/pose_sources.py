"""Pose sources for the trials: named factories of estimators with ``estimate(query, references)``.

- ``gt``: the ground truth the simulator knows (the ceiling); the query view handed to it
  carries ``T_cam_obj``. Every other source gets the query with ``T_cam_obj`` removed.
- ``coordar``: the shipped CoordAR checkpoint with its default selector (``fused+color``)
  (``coordar.estimator.PoseEstimator.from_pretrained()``).
- ``o3d``: the classical peer, Open3D FPFH + RANSAC + ICP
  (``coordar.baselines.o3d_registration.O3DRegistration``).

Sources are pluggable: :func:`register_pose_source` adds or replaces one, so trials run with
``gt`` alone before a checkpoint exists.
"""

from __future__ import annotations

from typing import Callable, Sequence

from coordar.errors import EstimationError, InputError
from coordar.types import PoseEstimate, RGBDView

#: Name of the ground-truth source (the only one that sees ``T_cam_obj``).
GROUND_TRUTH = "gt"


class PoseSourceUnavailable(InputError):
    """A pose source is not registered or cannot be built here (e.g. no checkpoint)."""


class GroundTruthEstimator:
    """Returns the query's own ``T_cam_obj`` (set by the simulator) with confidence 1."""

    def estimate(self, query: RGBDView, references: Sequence[RGBDView]) -> PoseEstimate:
        if query.T_cam_obj is None:
            raise EstimationError("gt: the query view carries no ground-truth T_cam_obj")
        return PoseEstimate(T_cam_obj=query.T_cam_obj.copy(), reference_index=-1,
                            confidence=1.0, inlier_ratio=1.0)


def _gt_factory():
    return GroundTruthEstimator()


def _o3d_factory():
    try:
        from coordar.baselines.o3d_registration import O3DRegistration
    except ImportError as exc:  # pragma: no cover - depends on the installed coordar
        raise PoseSourceUnavailable(f"o3d: the Open3D baseline cannot be imported: {exc}")
    return O3DRegistration()


def _coordar_factory():
    try:
        from coordar.estimator import PoseEstimator
    except ImportError as exc:
        raise PoseSourceUnavailable(
            f"coordar: coordar.estimator.PoseEstimator is not available ({exc}); or register "
            "a factory with graspkit.pose_sources.register_pose_source")
    try:
        return PoseEstimator.from_pretrained()  # the shipped checkpoint, its default selector
    except Exception as exc:  # a missing or broken checkpoint is reported, not raised raw
        raise PoseSourceUnavailable(f"coordar: could not load the shipped checkpoint: {exc}")


_FACTORIES: dict[str, Callable[[], object]] = {
    GROUND_TRUTH: _gt_factory, "o3d": _o3d_factory, "coordar": _coordar_factory,
}


def register_pose_source(name: str, factory: Callable[[], object]) -> None:
    """Add (or replace) a pose source: ``factory()`` returns an estimator."""
    if not name or not isinstance(name, str):
        raise InputError(f"name: expected a non-empty string, got {name!r}")
    if name == GROUND_TRUTH:
        raise InputError("name: 'gt' is reserved for the ground truth")
    _FACTORIES[name] = factory


def pose_source_names() -> list[str]:
    """Registered source names."""
    return sorted(_FACTORIES)


def make_pose_source(name: str) -> object:
    """Build the estimator of a named source.

    Raises:
        PoseSourceUnavailable: unknown name, or the source cannot be built here.
    """
    if name not in _FACTORIES:
        raise PoseSourceUnavailable(
            f"pose_source: unknown source {name!r}; known: {pose_source_names()}")
    return _FACTORIES[name]()
