"""Pose estimates in the BOP19 results format (the CSV the BOP toolkit's evaluation reads).

One header line ``scene_id,im_id,obj_id,score,R,t,time``, then one line per estimate: ``R`` is
the 3x3 rotation of ``T_cam_model`` as 9 numbers row-major separated by spaces, ``t`` its
translation in millimetres as 3 numbers, ``score`` the confidence (higher is better) and
``time`` the seconds the method took for *all* estimates of that image, the same on every line
of the image (the toolkit checks this), or -1 when unknown.

A results file is named ``METHOD_DATASET-SPLIT.csv`` for the toolkit (``METHOD`` without
``_``, ``DATASET`` without ``-`` or ``_``); :func:`results_filename` builds such a name.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass

import numpy as np

from coordar.errors import InputError
from coordar.geometry.transforms import make_transform
from coordar.validation import check_transform

HEADER = "scene_id,im_id,obj_id,score,R,t,time"


@dataclass(frozen=True)
class BopEstimate:
    """One pose estimate: ``T_cam_model`` 4x4 metres, ``score``, ``time_s`` (-1 = unknown)."""

    scene_id: int
    im_id: int
    obj_id: int
    score: float
    T_cam_model: np.ndarray
    time_s: float = -1.0


def write_bop19_csv(path: str, estimates: list[BopEstimate]) -> None:
    """Write ``estimates`` as a BOP19 results file (numbers printed exactly, ``repr``).

    Raises:
        InputError: a pose that is not rigid, a non-finite score, or two estimates of the same
            image with different times.
    """
    times: dict[tuple[int, int], float] = {}
    lines = [HEADER]
    for i, e in enumerate(estimates):
        T = check_transform(e.T_cam_model, f"estimates[{i}].T_cam_model")
        if not np.isfinite(e.score):
            raise InputError(f"estimates[{i}].score: must be finite, got {e.score}")
        key = (int(e.scene_id), int(e.im_id))
        if e.time_s >= 0 and abs(times.setdefault(key, float(e.time_s)) - e.time_s) > 1e-3:
            raise InputError(f"estimates[{i}].time_s: {e.time_s} differs from "
                             f"{times[key]} of another estimate of scene {key[0]} image "
                             f"{key[1]} (BOP19 times are per image)")
        R = " ".join(repr(float(x)) for x in T[:3, :3].reshape(-1))
        t = " ".join(repr(float(x)) for x in T[:3, 3] * 1000.0)
        lines.append(f"{int(e.scene_id)},{int(e.im_id)},{int(e.obj_id)},{float(e.score)!r},"
                     f"{R},{t},{float(e.time_s)!r}")
    tmp = f"{path}.tmp{os.getpid()}"
    with open(tmp, "w") as f:
        f.write("\n".join(lines) + "\n")
    os.replace(tmp, path)


def read_bop19_csv(path: str) -> list[BopEstimate]:
    """The estimates of a BOP19 results file (header optional, as for the toolkit)."""
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such results file")
    out = []
    with open(path) as f:
        for n, line in enumerate(f, start=1):
            line = line.strip()
            if not line or (n == 1 and line == HEADER):
                continue
            cells = line.split(",")
            try:
                if len(cells) != 7:
                    raise ValueError(f"{len(cells)} comma-separated fields, not 7")
                R = np.array(cells[4].split(), dtype=np.float64)
                t = np.array(cells[5].split(), dtype=np.float64)
                if R.size != 9 or t.size != 3:
                    raise ValueError(f"R has {R.size} numbers and t {t.size}, not 9 and 3")
                out.append(BopEstimate(int(cells[0]), int(cells[1]), int(cells[2]),
                                       float(cells[3]),
                                       make_transform(R.reshape(3, 3), t / 1000.0),
                                       float(cells[6])))
            except ValueError as exc:
                raise InputError(f"{path}: line {n}: {exc}") from None
    return out


def results_filename(method: str, dataset: str, split: str) -> str:
    """``METHOD_DATASET-SPLIT.csv`` with each part reduced to what the toolkit's parser
    accepts (``coordar+icp`` stays, ``my_data`` becomes ``mydata``, ``test_primesense``
    becomes ``test-primesense``: split ``test``, split type ``primesense``)."""
    m = re.sub(r"[^A-Za-z0-9+\-]", "-", method).strip("-")
    d = re.sub(r"[^A-Za-z0-9]", "", dataset)
    s = re.sub(r"[^A-Za-z0-9\-]", "-", split.replace("_", "-")).strip("-")
    if not (m and d and s):
        raise InputError(f"method, dataset, split: cannot make a results name of "
                         f"{method!r}, {dataset!r}, {split!r}")
    return f"{m}_{d}-{s}.csv"
