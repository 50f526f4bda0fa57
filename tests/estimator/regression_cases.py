"""The fixed cases of the shipped-checkpoint regression tests: how they are stored and made.

A case is one query and one posed reference of a held-out object, rendered by ``coordar bench``
(clutter, depth noise, the full 640x480 query), cut down to a window around the object in each
view (the intrinsics shifted with it) and its depth stored in millimetres, so that it fits a
small ``.npz`` beside the tests; with
its ground truth and model points for scoring. The tests read it with :func:`load_case`;
``python -m tests.estimator.regression_cases BENCH_CASE.npz OUT.npz "COMMAND"`` writes one from
a case file that ``coordar bench`` cached (``OUT/cases/<hash>/case_NNNNN.npz``), COMMAND being
the bench command that rendered it; the ``source`` field of each case's info holds it.
"""

from __future__ import annotations

import json
import sys
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from coordar.types import RGBDView

#: The window kept around the object: this many times the larger side of its mask's box (the
#: estimator's zoom-in crop takes 1.4, so the network sees the same pixels as in the full view).
WINDOW_BOX = 1.6
#: Depth is stored as uint16 millimetres, as a 16-bit depth sensor gives it; 0 = invalid.
DEPTH_UNIT_M = 1e-3


@dataclass(frozen=True)
class RegressionCase:
    """A query, its single posed reference, and what scores an estimate (never estimator input).

    Attributes:
        query: the query view (no ``T_cam_obj``). reference: the posed reference.
        T_cam_obj_gt: 4x4 true object pose in the query camera (metres).
        model_points: (N, 3) object-frame model points (metres), for ADD.
        info: ``object``, ``diameter_m``, ``symmetric``, ``rot_deg`` (query vs reference),
            ``visib_fract``, ``source``.
    """

    query: RGBDView
    reference: RGBDView
    T_cam_obj_gt: np.ndarray
    model_points: np.ndarray
    info: dict


def load_case(path: str | Path) -> RegressionCase:
    with np.load(path, allow_pickle=False) as d:
        query = RGBDView(d["q_rgb"], _metres(d["q_depth"]), d["q_mask"], d["q_K"])
        reference = RGBDView(d["r_rgb"], _metres(d["r_depth"]), d["r_mask"], d["r_K"],
                             T_cam_obj=d["r_T_cam_obj"])
        return RegressionCase(query, reference, d["T_cam_obj_gt"],
                              d["model_points"].astype(np.float64),
                              json.loads(str(d["info"])))


def _metres(depth_units: np.ndarray) -> np.ndarray:
    return (depth_units.astype(np.float64) * DEPTH_UNIT_M).astype(np.float32)


def _units(depth_m: np.ndarray) -> np.ndarray:
    return np.round(depth_m.astype(np.float64) / DEPTH_UNIT_M).astype(np.uint16)


def _window(view: RGBDView) -> RGBDView:
    """The view cut to a square of ``WINDOW_BOX`` x its mask's box around the object (clipped to
    the image), ``K`` shifted with it."""
    v, u = np.nonzero(view.mask)
    half = int(np.ceil(WINDOW_BOX * (max(np.ptp(u), np.ptp(v)) + 1) / 2))
    cu, cv = (int(u.min()) + int(u.max())) // 2, (int(v.min()) + int(v.max())) // 2
    H, W = view.shape
    x0, y0 = max(cu - half, 0), max(cv - half, 0)
    x1, y1 = min(cu + half, W), min(cv + half, H)
    K = view.K.copy()
    K[0, 2] -= x0
    K[1, 2] -= y0
    return replace(view, rgb=view.rgb[y0:y1, x0:x1].copy(), depth=view.depth[y0:y1, x0:x1].copy(),
                   mask=view.mask[y0:y1, x0:x1].copy(), K=K)


def write_case(bench_case_path: str | Path, out_path: str | Path, command: str,
               model_points: int = 1000) -> None:
    """The single-reference case of a ``coordar bench`` case file, windowed, as ``out_path``
    (``command``: the bench command that rendered it, kept in the info)."""
    from coordar.bench.cases import BenchCase

    case = BenchCase.load(bench_case_path)
    query, reference = _window(case.query), _window(case.single_reference)
    keep = np.random.default_rng(0).choice(len(case.model_points),
                                           min(model_points, len(case.model_points)), False)
    info = {"object": case.object_name, "diameter_m": float(case.diameter_m),
            "symmetric": bool(case.symmetric), "rot_deg": float(case.rot_deg),
            "visib_fract": float(case.visib_fract),
            "source": {"command": command, "case_id": int(case.case_id), "meta": case.meta}}
    np.savez_compressed(
        out_path, q_rgb=query.rgb, q_depth=_units(query.depth), q_mask=query.mask, q_K=query.K,
        r_rgb=reference.rgb, r_depth=_units(reference.depth), r_mask=reference.mask,
        r_K=reference.K,
        r_T_cam_obj=reference.T_cam_obj, T_cam_obj_gt=case.T_cam_obj_gt,
        model_points=case.model_points[np.sort(keep)].astype(np.float32),
        info=np.array(json.dumps(info)))


if __name__ == "__main__":
    write_case(sys.argv[1], sys.argv[2], sys.argv[3])
