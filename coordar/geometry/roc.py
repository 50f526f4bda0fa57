"""Reference Object Coordinate (ROC) maps.

A ROC map stores, at every object pixel, the 3D surface point expressed in the *reference*
camera frame and normalised by ``S`` (paper, Sec. 3 and appendix):

    X_R = S Pi^-1(D_R)[M_R]                    (reference view)
    X_Q = S T_ref_query Pi^-1(D_Q)[M_Q]         (query view)

``S`` is a similarity built from the reference view alone: ``S p = (p - c) / d + 0.5`` where
``c`` is the centre of the visible object points (per-axis median, robust to stray depth) and
``d`` the diameter estimate ``d = D_median * sqrt(w^2 + h^2) / ((fx + fy) / 2)`` from the mask's
bounding box ``w x h`` (pixels) and the median mask depth ``D_median`` (metres). Object points
then fall roughly in [0, 1]^3. Background pixels hold 0 and are told apart by the mask channel,
which every consumer carries alongside the three coordinate channels.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordar.errors import InputError
from coordar.geometry.camera import backproject, depth_to_xyz_map
from coordar.geometry.transforms import transform_points
from coordar.validation import check_depth, check_intrinsics, check_mask, check_transform

#: Value stored at background pixels of a ROC map (the mask channel says which pixels are real).
ROC_BACKGROUND = 0.0


@dataclass(frozen=True)
class RocFrame:
    """The normalisation ``S``: centre ``center`` (3,) metres in the reference camera frame and
    scale ``diameter`` (metres)."""

    center: np.ndarray
    diameter: float

    def to_roc(self, points: np.ndarray) -> np.ndarray:
        """``S``: (..., 3) reference-camera metres -> (..., 3) normalised coordinates."""
        return (np.asarray(points, dtype=np.float64) - self.center) / self.diameter + 0.5

    def from_roc(self, roc: np.ndarray) -> np.ndarray:
        """``S^-1``: (..., 3) normalised coordinates -> (..., 3) reference-camera metres."""
        return (np.asarray(roc, dtype=np.float64) - 0.5) * self.diameter + self.center


def estimate_diameter(depth: np.ndarray, mask: np.ndarray, K: np.ndarray) -> float:
    """The paper's diameter estimate ``d = D_median * sqrt(w^2 + h^2) / ((fx + fy) / 2)`` (m).

    Args:
        depth: HxW z-depth in metres.
        mask: HxW bool object mask.
        K: 3x3 intrinsics.
    """
    depth = check_depth(depth)
    mask = check_mask(mask, shape=depth.shape)
    K = check_intrinsics(K)
    valid = mask & (depth > 0)
    if not valid.any():
        raise InputError("depth: no valid depth inside the mask")
    v, u = np.nonzero(mask)
    w = u.max() - u.min() + 1
    h = v.max() - v.min() + 1
    d_median = float(np.median(depth[valid]))
    return d_median * float(np.hypot(w, h)) / ((K[0, 0] + K[1, 1]) / 2.0)


def estimate_roc_frame(depth: np.ndarray, mask: np.ndarray, K: np.ndarray) -> RocFrame:
    """``S`` from one view: centre = per-axis median of the masked points, scale = diameter."""
    diameter = estimate_diameter(depth, mask, K)
    points, _ = backproject(depth, K, mask)
    if len(points) == 0:
        raise InputError("depth: no valid depth inside the mask")
    return RocFrame(center=np.median(points, axis=0), diameter=diameter)


def roc_map(
    depth: np.ndarray, mask: np.ndarray, K: np.ndarray, frame: RocFrame,
    T_ref_cam: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """ROC map of a view: its points mapped into the reference camera and normalised by ``frame``.

    Args:
        depth: HxW z-depth (m); mask: HxW bool; K: 3x3 intrinsics of this view.
        frame: the reference view's normalisation ``S``.
        T_ref_cam: 4x4 transform from this view's camera into the reference camera
            (``T_ref_query`` for a query; identity, the default, for the reference itself).

    Returns:
        roc: HxWx3 float32, ``ROC_BACKGROUND`` outside ``valid``.
        valid: HxW bool, mask & (depth > 0).
    """
    depth = check_depth(depth)
    mask = check_mask(mask, shape=depth.shape, min_pixels=1)
    xyz = depth_to_xyz_map(depth, K).reshape(-1, 3)
    if T_ref_cam is not None:
        xyz = transform_points(check_transform(T_ref_cam, "T_ref_cam"), xyz)
    roc = frame.to_roc(xyz).reshape(depth.shape + (3,)).astype(np.float32)
    valid = mask & (depth > 0)
    roc[~valid] = ROC_BACKGROUND
    return roc, valid


def reference_roc_map(
    depth: np.ndarray, mask: np.ndarray, K: np.ndarray
) -> tuple[np.ndarray, np.ndarray, RocFrame]:
    """``X_R``: the reference view's ROC map, its valid mask and the frame ``S`` it defines."""
    frame = estimate_roc_frame(depth, mask, K)
    roc, valid = roc_map(depth, mask, K, frame)
    return roc, valid, frame


def query_roc_map(
    depth: np.ndarray, mask: np.ndarray, K: np.ndarray, T_ref_query: np.ndarray, frame: RocFrame
) -> tuple[np.ndarray, np.ndarray]:
    """``X_Q = S T_ref_query Pi^-1(D_Q)[M_Q]``: ground-truth query ROC map and its valid mask."""
    return roc_map(depth, mask, K, frame, T_ref_cam=T_ref_query)
