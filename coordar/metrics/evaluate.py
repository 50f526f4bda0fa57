"""All errors of one estimate from 4x4 poses, and the summary of many.

This is the entry point for the benchmark: ``evaluate_pose(T_est, T_gt, ...)`` per sample, then
``summarize([...])``. Poses here are 4x4 ``T_cam_obj`` transforms (object -> camera, metres);
the underlying metrics in :mod:`coordar.metrics.pose_error` and :mod:`coordar.metrics.vsd`
take the ``(R, t)`` blocks.

Example:
    >>> from coordar.metrics import MeshDepthRenderer, evaluate_pose, summarize
    >>> renderer = MeshDepthRenderer.from_mesh(mesh)  # once per object
    >>> errors = [evaluate_pose(T_est, T_gt, points, diameter, K=K, mesh=renderer,
    ...                         depth_test=depth) for T_est, T_gt, depth in samples]
    >>> summarize(errors)["ar"]  # percent
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Sequence

import numpy as np

from coordar.errors import InputError
from coordar.metrics._checks import check_diameter, check_image_size, check_model_points
from coordar.metrics.pose_error import add, adds, mspd, mssd
from coordar.metrics.recall import summarize_errors
from coordar.metrics.thresholds import BOP19_VSD_TAUS
from coordar.metrics.vsd import vsd
from coordar.validation import check_depth, check_transform


@dataclass(frozen=True)
class PoseErrors:
    """Errors of one estimate against its ground truth.

    Attributes:
        add_m, adds_m: ADD and ADD-S in metres (``inf`` for a missing estimate).
        diameter_m: object diameter in metres.
        symmetric: whether ADD(-S) uses ADD-S for this object.
        mssd_m: MSSD in metres, or None when not computed.
        mspd_px: MSPD in pixels, or None when not computed (needs ``K``).
        vsd: (T,) VSD errors per BOP19 tau, or None (needs ``K``, ``mesh`` and ``depth_test``).
        image_width: width in pixels of the image (for the MSPD thresholds), or None.
    """

    add_m: float
    adds_m: float
    diameter_m: float
    symmetric: bool = False
    mssd_m: float | None = None
    mspd_px: float | None = None
    vsd: np.ndarray | None = None
    image_width: int | None = None

    @property
    def add_or_adds_m(self) -> float:
        """ADD-S when the object is symmetric, ADD otherwise (metres)."""
        return self.adds_m if self.symmetric else self.add_m


def evaluate_pose(
    T_est: np.ndarray | None, T_gt: np.ndarray, model_points: np.ndarray, diameter: float, *,
    symmetric: bool = False, symmetries: Sequence[np.ndarray] | None = None,
    K: np.ndarray | None = None, image_width: int | None = None, mesh: Any = None,
    depth_test: np.ndarray | None = None,
) -> PoseErrors:
    """Every error of one estimate; the BOP ones when their inputs are given.

    Args:
        T_est: 4x4 estimated ``T_cam_obj``, or None for a missing estimate (all errors inf,
            VSD 1: a miss at every threshold).
        T_gt: 4x4 ground-truth ``T_cam_obj``.
        model_points: (N, 3) object-frame model points in metres.
        diameter: object diameter in metres.
        symmetric: flag for ADD(-S).
        symmetries: 4x4 object-frame symmetry transforms for MSSD/MSPD (None = identity).
        K: 3x3 intrinsics; enables MSPD (and VSD with ``mesh`` and ``depth_test``).
        image_width: image width in pixels for the MSPD thresholds; taken from ``depth_test``
            when that is given.
        mesh: object mesh for VSD (Open3D TriangleMesh, (vertices, triangles) or a
            :class:`~coordar.metrics.render.MeshDepthRenderer`, in metres, object frame);
            pass a renderer when evaluating many samples of one object, to build it once.
        depth_test: (H, W) test depth in metres for VSD.
    """
    T_gt = check_transform(T_gt, "T_gt")
    model_points = check_model_points(model_points)
    diameter = check_diameter(diameter)
    if not isinstance(symmetric, (bool, np.bool_)):
        raise InputError(f"symmetric: expected a bool, got {type(symmetric).__name__}")
    if depth_test is not None:
        depth_test = check_depth(depth_test, "depth_test")
        image_width = depth_test.shape[1]
    if K is not None and image_width is None:
        raise InputError("image_width: needed with K for MSPD (or pass depth_test)")
    if image_width is not None:
        image_width, _ = check_image_size(image_width, 1, ("image_width", "unused"))
    want_vsd = K is not None and mesh is not None and depth_test is not None
    if (mesh is not None or depth_test is not None) and not want_vsd:
        raise InputError("mesh, depth_test: VSD needs K, mesh and depth_test together")

    if T_est is None:
        inf = float("inf")
        return PoseErrors(
            add_m=inf, adds_m=inf, diameter_m=diameter, symmetric=bool(symmetric), mssd_m=inf,
            mspd_px=inf if K is not None else None,
            vsd=np.ones(len(BOP19_VSD_TAUS)) if want_vsd else None, image_width=image_width)
    T_est = check_transform(T_est, "T_est")
    poses = (T_est[:3, :3], T_est[:3, 3], T_gt[:3, :3], T_gt[:3, 3])
    return PoseErrors(
        add_m=add(*poses, model_points),
        adds_m=adds(*poses, model_points),
        diameter_m=diameter,
        symmetric=bool(symmetric),
        mssd_m=mssd(*poses, model_points, symmetries),
        mspd_px=mspd(*poses, K, model_points, symmetries) if K is not None else None,
        vsd=vsd(*poses, depth_test, K, mesh, diameter)
        if want_vsd else None,
        image_width=image_width,
    )


def summarize(errors: Sequence[PoseErrors]) -> dict[str, float]:
    """Scores in percent of many :class:`PoseErrors`; see :func:`summarize_errors` for keys.

    The BOP scores are included only when every sample has the corresponding error.
    """
    errors = list(errors)
    if not errors or not all(isinstance(e, PoseErrors) for e in errors):
        raise InputError("errors: expected a non-empty sequence of PoseErrors")

    def column(attr: str):
        values = [getattr(e, attr) for e in errors]
        return None if any(v is None for v in values) else values

    vsd_rows = column("vsd")
    mspd_px = column("mspd_px")
    return summarize_errors(
        add_m=[e.add_m for e in errors],
        adds_m=[e.adds_m for e in errors],
        diameter_m=[e.diameter_m for e in errors],
        symmetric=[e.symmetric for e in errors],
        mssd_m=column("mssd_m"),
        mspd_px=mspd_px,
        vsd_errors=np.stack(vsd_rows) if vsd_rows is not None else None,
        image_width=column("image_width") if mspd_px is not None else None,
    )
