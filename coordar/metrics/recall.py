"""From per-sample errors to scores: recall at a threshold, AUC, BOP average recall, summary.

Errors are non-negative floats; a missing estimate should be given the error ``inf`` (VSD: 1)
so it counts as a miss. Fractions are returned in [0, 1], except by :func:`summarize_errors`,
which reports percent. Thresholds are strict: a sample is correct when ``error < threshold``.
"""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError
from coordar.metrics._checks import check_errors
from coordar.metrics.thresholds import (
    ADD_RECALL_FRACTION, AUC_MAX_THRESHOLD_M, BOP19_MSSD_FRACTIONS, BOP19_VSD_THETAS,
    mspd_thresholds_px,
)


def _per_sample(values, n: int, name: str, dtype=np.float64) -> np.ndarray:
    """Broadcast a scalar or an (N,) array of per-sample values to (N,)."""
    values = np.asarray(values, dtype=dtype)
    if values.ndim == 0:
        return np.full(n, values, dtype=dtype)
    if values.shape != (n,):
        raise InputError(f"{name}: expected a scalar or shape ({n},), got {values.shape}")
    return values


def _check_thresholds(thresholds, n: int) -> np.ndarray:
    """Thresholds (M,) shared by all samples or (N, M) per sample; returns (N or 1, M)."""
    thresholds = np.asarray(thresholds, dtype=np.float64)
    if thresholds.ndim == 1:
        thresholds = thresholds[None, :]
    if thresholds.ndim != 2 or thresholds.shape[1] == 0 or thresholds.shape[0] not in (1, n):
        raise InputError(
            f"thresholds: expected shape (M,) or ({n}, M), got {np.shape(thresholds)}")
    if not np.all(np.isfinite(thresholds)) or np.any(thresholds <= 0):
        raise InputError("thresholds: must be finite and positive")
    return thresholds


def recall_at_diameter(errors_m, diameter_m, fraction: float = ADD_RECALL_FRACTION) -> float:
    """Fraction of samples whose error is below ``fraction`` x diameter (ADD / ADD-S recall).

    Args:
        errors_m: (N,) errors in metres (ADD, ADD-S, ...).
        diameter_m: object diameter in metres, a scalar or (N,) per sample.
        fraction: threshold as a fraction of the diameter (LINEMOD convention: 0.1).
    """
    errors_m = check_errors(errors_m, "errors_m")
    if errors_m.ndim != 1:
        raise InputError(f"errors_m: expected shape (N,), got {errors_m.shape}")
    diameter_m = _per_sample(diameter_m, len(errors_m), "diameter_m")
    if not np.all(np.isfinite(diameter_m)) or np.any(diameter_m <= 0):
        raise InputError("diameter_m: must be finite and positive")
    if not np.isfinite(fraction) or fraction <= 0:
        raise InputError(f"fraction: must be a finite positive number, got {fraction}")
    return float(np.mean(errors_m < fraction * diameter_m))


def auc(errors_m, max_threshold_m: float = AUC_MAX_THRESHOLD_M, method: str = "exact") -> float:
    """Area under the accuracy-threshold curve, thresholds 0..``max_threshold_m``, in [0, 1].

    The accuracy at threshold ``s`` is the fraction of errors below ``s``; the area under that
    curve over ``[0, max_threshold_m]`` is divided by ``max_threshold_m`` (YCB-Video convention
    of PoseCNN, 10 cm). Two integrations:

    - ``"exact"`` (default): the continuous integral, which has no threshold step. It is the
      limit of a threshold grid as the step goes to 0 and equals ``mean(clip(1 - e / max, 0, 1))``;
      a 1000-step grid (0.1 mm) differs from it by less than 0.001.
    - ``"posecnn"``: the VOC-style integration of the YCB-Video toolbox (``VOCap``): sorted
      errors up to the maximum are the curve's steps, each step's width weighted by the accuracy
      at its right end. It reproduces published numbers and overestimates the exact area by at
      most ``1 / N`` (for one sample below the maximum it returns 1 whatever the error).

    Args:
        errors_m: (N,) errors in metres; ``inf`` for a missing estimate.
        max_threshold_m: the largest threshold in metres (0.1).
        method: ``"exact"`` or ``"posecnn"``.
    """
    errors_m = check_errors(errors_m, "errors_m")
    if errors_m.ndim != 1:
        raise InputError(f"errors_m: expected shape (N,), got {errors_m.shape}")
    if not np.isfinite(max_threshold_m) or max_threshold_m <= 0:
        raise InputError(
            f"max_threshold_m: must be a finite positive number, got {max_threshold_m}")
    if method == "exact":
        return float(np.mean(np.clip(1.0 - errors_m / max_threshold_m, 0.0, 1.0)))
    if method != "posecnn":
        raise InputError(f"method: expected 'exact' or 'posecnn', got {method!r}")
    n = len(errors_m)
    order = np.sort(errors_m)
    kept = order <= max_threshold_m
    if not kept.any():
        return 0.0
    rec = order[kept]  # (k,) ascending
    acc = np.arange(1, len(rec) + 1) / n  # (k,) accuracy reached at each step
    mrec = np.concatenate([[0.0], rec, [max_threshold_m]])
    mpre = np.concatenate([[0.0], acc, [acc[-1]]])
    mpre = np.maximum.accumulate(mpre)
    change = np.nonzero(mrec[1:] != mrec[:-1])[0] + 1
    return float(np.sum((mrec[change] - mrec[change - 1]) * mpre[change]) / max_threshold_m)


def average_recall(errors, thresholds) -> float:
    """BOP average recall: mean over the threshold grid of the fraction of errors below it.

    Args:
        errors: (N,) per-sample errors, or (N, K) with K error variants per sample (VSD: one
            column per tau); the mean runs over samples, variants and thresholds.
        thresholds: (M,) thresholds shared by all samples, or (N, M) per sample (e.g. MSSD
            thresholds scaled by each object's diameter), in the errors' units.

    Returns:
        The average recall in [0, 1].
    """
    errors = check_errors(errors, "errors")
    if errors.ndim == 1:
        errors = errors[:, None]  # (N, 1)
    thresholds = _check_thresholds(thresholds, errors.shape[0])  # (N or 1, M)
    correct = errors[:, :, None] < thresholds[:, None, :]  # (N, K, M)
    return float(correct.mean())


def summarize_errors(
    add_m, adds_m, diameter_m, symmetric=False, mssd_m=None, mspd_px=None, vsd_errors=None,
    image_width=None,
) -> dict[str, float]:
    """All scores of a set of samples, in percent.

    Args:
        add_m, adds_m: (N,) ADD and ADD-S errors in metres.
        diameter_m: object diameters in metres, scalar or (N,).
        symmetric: bool or (N,) bool, which samples use ADD-S in ADD(-S).
        mssd_m: optional (N,) MSSD errors in metres.
        mspd_px: optional (N,) MSPD errors in pixels; needs ``image_width``.
        vsd_errors: optional (N, T) VSD errors, one column per BOP19 tau.
        image_width: image width in pixels, scalar or (N,), for the MSPD thresholds.

    Returns:
        ``num_samples``; ``add_recall``, ``adds_recall``, ``add_or_adds_recall`` (at 0.1 d);
        ``auc_add``, ``auc_adds`` (exact integration, 0..10 cm); and, for the BOP errors given,
        ``ar_mssd``, ``ar_mspd``, ``ar_vsd``; ``ar`` (their mean) when all three are given.
        Every score is in percent.
    """
    add_m = check_errors(add_m, "add_m")
    adds_m = check_errors(adds_m, "adds_m")
    n = len(add_m)
    if add_m.shape != (n,) or adds_m.shape != (n,):
        raise InputError(f"adds_m: shape {adds_m.shape} must match add_m {add_m.shape}, (N,)")
    diameter_m = _per_sample(diameter_m, n, "diameter_m")
    symmetric = _per_sample(symmetric, n, "symmetric", dtype=bool)
    add_or_adds_m = np.where(symmetric, adds_m, add_m)
    out = {
        "num_samples": float(n),
        "add_recall": 100.0 * recall_at_diameter(add_m, diameter_m),
        "adds_recall": 100.0 * recall_at_diameter(adds_m, diameter_m),
        "add_or_adds_recall": 100.0 * recall_at_diameter(add_or_adds_m, diameter_m),
        "auc_add": 100.0 * auc(add_m),
        "auc_adds": 100.0 * auc(adds_m),
    }
    if mssd_m is not None:
        mssd_m = check_errors(mssd_m, "mssd_m")
        if mssd_m.shape != (n,):
            raise InputError(f"mssd_m: expected shape ({n},), got {mssd_m.shape}")
        thresholds = diameter_m[:, None] * BOP19_MSSD_FRACTIONS[None, :]  # (N, 10)
        out["ar_mssd"] = 100.0 * average_recall(mssd_m, thresholds)
    if mspd_px is not None:
        mspd_px = check_errors(mspd_px, "mspd_px")
        if mspd_px.shape != (n,):
            raise InputError(f"mspd_px: expected shape ({n},), got {mspd_px.shape}")
        if image_width is None:
            raise InputError("image_width: needed to scale the MSPD thresholds (BOP: width/640)")
        widths = _per_sample(image_width, n, "image_width")
        thresholds = np.stack([mspd_thresholds_px(w) for w in widths])  # (N, 10)
        out["ar_mspd"] = 100.0 * average_recall(mspd_px, thresholds)
    if vsd_errors is not None:
        vsd_errors = check_errors(vsd_errors, "vsd_errors")
        if vsd_errors.ndim != 2 or vsd_errors.shape[0] != n:
            raise InputError(f"vsd_errors: expected shape ({n}, T), got {vsd_errors.shape}")
        out["ar_vsd"] = 100.0 * average_recall(vsd_errors, BOP19_VSD_THETAS)
    if all(k in out for k in ("ar_vsd", "ar_mssd", "ar_mspd")):
        out["ar"] = (out["ar_vsd"] + out["ar_mssd"] + out["ar_mspd"]) / 3.0
    return out
