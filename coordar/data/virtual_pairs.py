"""Training pairs whose reference is a virtual view: the network learns to read what the
estimator feeds it.

With one reference, :class:`coordar.estimator.CoordAREstimator` also runs the network on
virtual views of it (:func:`coordar.views.virtual.virtual_references`: the reference's own
surface, turned and splatted), and for a query far round the object a virtual view's hypothesis
is often the one that is right. Rendered pairs never show the network such a view: splat
texture, the reference's unseen side left empty, a black background. :func:`virtual_pair`
rebuilds a rendered pair with its reference replaced by the virtual view the estimator would
make that is nearest the query in rotation (one of the estimator's four turns, by an angle
drawn around its ``virtual_angle_deg``), cropped as the estimator crops it. The query and its
ground truth are untouched; the target follows from the virtual view's known pose.
"""

from __future__ import annotations

import numpy as np

from coordar.data.pairs import PairRecord
from coordar.errors import InputError
from coordar.estimator import EstimatorConfig
from coordar.geometry.transforms import rotation_angle
from coordar.types import RGBDView
from coordar.views.crops import zoom_in
from coordar.views.virtual import turned_view, virtual_turns

#: The estimator's virtual views: this many turns about axes in the reference's image plane.
TURNS = EstimatorConfig().virtual_views


def padded_view(view: RGBDView, pad: int) -> RGBDView:
    """``view`` on a canvas ``pad`` pixels wider on every side (RGB black, depth 0, mask off),
    the intrinsics' principal point moved to match, so a turned view of it is not cut at the
    crop's edge."""
    if pad < 0:
        raise InputError(f"pad: expected >= 0 pixels, got {pad}")
    K = np.asarray(view.K, np.float64).copy()
    K[0, 2] += pad
    K[1, 2] += pad
    return RGBDView(rgb=np.pad(view.rgb, ((pad, pad), (pad, pad), (0, 0))),
                    depth=np.pad(view.depth, pad), mask=np.pad(view.mask, pad), K=K,
                    T_cam_obj=view.T_cam_obj)


def virtual_pair(pair: PairRecord, angle_deg: float, padding: float = 1.4,
                 min_pixels: int = 64) -> dict | None:
    """``pair`` with its reference replaced by a virtual view of it (fields of
    :class:`~coordar.data.pairs.PairRecord`, depth in metres), or None when that view shows
    fewer than ``min_pixels`` pixels.

    Of the :data:`TURNS` turns by ``angle_deg`` degrees
    (:func:`~coordar.views.virtual.virtual_turns`), the one whose view is nearest the query in
    rotation is rendered, on a canvas half the crop wider each side, and cropped around its mask
    with ``padding`` to the crop size, as the estimator crops its references.
    """
    try:
        ref = pair.ref_view()
    except InputError:  # too few pixels to make a view of
        return None
    R_ref_obj, R_qry_obj = pair.ref_T_cam_obj[:3, :3], pair.qry_T_cam_obj[:3, :3]
    turns = virtual_turns(TURNS, angle_deg)
    gaps = [rotation_angle(R @ R_ref_obj, R_qry_obj) for R in turns]
    R = turns[int(np.argmin(gaps))]
    size = ref.shape[0]
    try:
        view = turned_view(padded_view(ref, size // 2), R)
    except InputError:
        return None
    if int(view.mask.sum()) < min_pixels:
        return None
    crop = zoom_in(view, size, padding)
    if int(crop.mask.sum()) < min_pixels:
        return None
    return {
        "ref_rgb": crop.rgb, "ref_depth": crop.depth, "ref_mask": crop.mask, "ref_K": crop.K,
        "ref_T_cam_obj": view.T_cam_obj,
        "qry_rgb": pair.qry_rgb, "qry_depth": pair.qry_depth, "qry_mask": pair.qry_mask,
        "qry_K": pair.qry_K, "qry_T_cam_obj": pair.qry_T_cam_obj,
        "diameter": pair.diameter,
        "rot_deg": float(np.degrees(rotation_angle(view.T_cam_obj, pair.qry_T_cam_obj))),
        "visib_fract": pair.visib_fract, "object_id": pair.object_id,
    }


def virtual_pairs(source, seed: int, angle_deg: tuple[float, float] = (60.0, 90.0),
                  start: int = 0, stop: int | None = None):
    """Yield ``(i, pair)`` for the pairs ``start .. stop - 1`` of a
    :class:`~coordar.data.pairs.PairDataset` ``source``, each with a virtual reference
    (:func:`virtual_pair`, its angle drawn uniformly from ``angle_deg`` with a generator
    seeded by ``(seed, i)``, so the output does not depend on where a run resumed). A pair
    whose virtual view is empty keeps its rendered reference, so pair ``i`` of the output is
    always made from pair ``i`` of the source."""
    lo, hi = angle_deg
    if not 0.0 < lo <= hi < 180.0:
        raise InputError(f"angle_deg: expected 0 < low <= high < 180 degrees, got {angle_deg}")
    stop = len(source) if stop is None else min(int(stop), len(source))
    for i in range(start, stop):
        rng = np.random.default_rng([seed, i])
        record = source[i]
        out = virtual_pair(record, float(rng.uniform(lo, hi)))
        if out is None:
            out = {name: getattr(record, name) for name in record.__dataclass_fields__}
        yield i, out
