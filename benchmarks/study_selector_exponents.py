"""Study: would other exponents on the ``fused+color`` factors, or more factors, choose better?

The shipped score is the plain product of the factors of
:func:`coordar.selection.fused_color.fused_color_terms`. This study fits exponents to them (and, as
candidates, to a few more per-hypothesis signals) by a conditional logit: over every case, the
softmax of ``sum_j w_j log f_j`` across the case's hypotheses should put its mass on the right
ones (ADD(-S) under 0.1 d), with an L2 pull of ``--lam`` towards the shipped exponents (1 on the
factors, 0 on the candidates). Each development set is read with exponents fitted on the other
sets (leave one set out), so no set chooses its own exponents::

    python benchmarks/study_selector_exponents.py bench_out/dev/cases/<hash> \\
        bench_out/dev2/cases/<hash> bench_out/dev_uniform/cases/<hash> --refs 8

Each case runs the default ``estimate()`` once with its single reference and once with
``--refs`` references; the pools and their signals are cached per case under ``--cache``
(a re-run only fits). Prints, per set and reference count, the cases chosen right by the
shipped product, by the fitted exponents, and by the oracle (a right hypothesis on offer).
"""

from __future__ import annotations

import argparse
import glob
import os
import pickle
import sys

import numpy as np
from scipy.optimize import minimize
from scipy.spatial import cKDTree
from tqdm import tqdm

from coordar.bench.cases import BenchCase
from coordar.errors import EstimationError
from coordar.estimator import PoseEstimator
from coordar.geometry.roc import estimate_diameter
from coordar.metrics import evaluate_pose
from coordar.selection.consistency import fused_scores
from coordar.selection.fused_color import FUSED_COLOR_TERMS, fused_color_terms, surface_fit
from coordar.selection.miou import miou_scores
from coordar.selection.surface import fused_reference_surface, query_points

#: Candidate signals beside the factors: the ``fused`` score (silhouette IoU x depth
#: agreement), the paper's ``miou``, the fraction of query points within 2 % of the diameter of
#: the fused surface, the RANSAC inlier ratio and the mean token confidence.
CANDIDATES = ("fused", "miou", "fit2", "inlier", "tokconf")
VARIANTS = {
    "the factors": FUSED_COLOR_TERMS,
    **{f"the factors + {c}": FUSED_COLOR_TERMS + (c,) for c in CANDIDATES},
    "the factors + all five": FUSED_COLOR_TERMS + CANDIDATES,
}
FLOOR = 1e-3  # log of a factor at zero


def pool_signals(est: PoseEstimator, case: BenchCase, refs: list) -> dict | None:
    """Every hypothesis of ``estimate()``: its signals (name -> (H,)) and ADD(-S) error / d."""
    try:
        hypotheses = est.estimate(case.query, refs).hypotheses
    except EstimationError:
        return None
    d = case.diameter_m
    err = np.array([evaluate_pose(h.T_cam_obj, case.T_cam_obj_gt, case.model_points, d,
                                  symmetric=case.symmetric).add_or_adds_m for h in hypotheses])
    surface = fused_reference_surface(refs)
    signals = dict(fused_color_terms(hypotheses, case.query, refs, surface))
    signals["fused"] = fused_scores(hypotheses, case.query, refs, cloud=surface[0])
    signals["miou"] = miou_scores(hypotheses, case.query, refs)
    points = query_points(case.query, 3000)
    tol = 0.02 * estimate_diameter(case.query.depth, case.query.mask, case.query.K)
    tree = cKDTree(surface[0])
    signals["fit2"] = np.array([surface_fit(tree, h.T_cam_obj, points, tol) for h in hypotheses])
    signals["inlier"] = np.array([h.inlier_ratio for h in hypotheses])
    signals["tokconf"] = np.array([h.token_confidence for h in hypotheses])
    return {"signals": signals, "err": err / d}


def collect(folder: str, cache: str, refs: int, est: PoseEstimator) -> dict[int, list[dict]]:
    """Pools of every case in ``folder`` for 1 and ``refs`` references, cached per case."""
    os.makedirs(cache, exist_ok=True)
    pools: dict[int, list[dict]] = {1: [], refs: []}
    for path in tqdm(sorted(glob.glob(os.path.join(folder, "case_*.npz"))),
                     desc=os.path.basename(cache)):
        cached = os.path.join(cache, os.path.basename(path)[:-4] + ".pkl")
        if os.path.exists(cached):
            with open(cached, "rb") as f:
                record = pickle.load(f)
        else:
            case = BenchCase.load(path)
            record = {k: pool_signals(est, case, [case.single_reference] if k == 1
                                      else list(case.references[:k])) for k in pools}
            with open(cached + ".tmp", "wb") as f:
                pickle.dump(record, f)
            os.replace(cached + ".tmp", cached)  # a crash leaves no half-written cache
        for k in pools:
            if record.get(k) is not None:
                pools[k].append(record[k])
    return pools


def log_signals(pool: dict, names: tuple[str, ...]) -> np.ndarray:
    """(H, F) log of the named signals, floored at ``FLOOR``."""
    return np.stack([np.log(np.maximum(pool["signals"][n], FLOOR)) for n in names], axis=1)


def right_ones(pool: dict) -> np.ndarray:
    return pool["err"] < 0.1


def chosen_right(pools: list[dict], names: tuple[str, ...], w: np.ndarray) -> int:
    """Cases whose highest-scored hypothesis is right."""
    return int(sum(right_ones(p)[np.argmax(log_signals(p, names) @ w)] for p in pools))


def fit_exponents(pools: list[dict], names: tuple[str, ...], lam: float) -> np.ndarray:
    """Exponents maximising the conditional-logit likelihood of the right hypotheses."""
    w0 = np.array([1.0 if n in FUSED_COLOR_TERMS else 0.0 for n in names])
    # cases with all or none of their hypotheses right say nothing about the exponents
    data = [(log_signals(p, names), right_ones(p)) for p in pools
            if right_ones(p).any() and not right_ones(p).all()]

    def loss(w):
        total, grad = lam * np.sum((w - w0) ** 2), 2 * lam * (w - w0)
        for x, right in data:
            s = x @ w
            p = np.exp(s - s.max())
            p /= p.sum()
            p_right = p[right].sum()
            total -= np.log(p_right + 1e-300)
            grad -= (p[right] @ x[right]) / (p_right + 1e-300) - p @ x
        return total, grad

    return minimize(loss, w0, jac=True, method="L-BFGS-B").x


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("cases", nargs="+", help="folders of bench case_*.npz (development sets)")
    parser.add_argument("--refs", type=int, default=8)
    parser.add_argument("--cache", default="bench_out/selector_exponents")
    parser.add_argument("--lam", type=float, default=1.0)
    parser.add_argument("--checkpoint", default=None)
    args = parser.parse_args()
    if len(args.cases) < 2:
        parser.error("leave-one-set-out needs at least two case folders")
    est = PoseEstimator.from_pretrained(args.checkpoint)
    sets = {}
    for folder in args.cases:
        name = f"{os.path.basename(os.path.dirname(os.path.dirname(folder.rstrip('/'))))}_" \
               f"{os.path.basename(folder.rstrip('/'))}"
        sets[name] = collect(folder, os.path.join(args.cache, name), args.refs, est)
    for k in sorted({1, args.refs}):
        print(f"\n{k} reference(s); right of n: shipped product / fitted (other sets) / oracle")
        for label, names in VARIANTS.items():
            cells, totals = [], np.zeros(3, int)
            for held in sets:
                train = [p for s in sets if s != held for p in sets[s][k]]
                w = fit_exponents(train, names, args.lam)
                test = sets[held][k]
                row = (chosen_right(test, FUSED_COLOR_TERMS, np.ones(len(FUSED_COLOR_TERMS))),
                       chosen_right(test, names, w), sum(right_ones(p).any() for p in test))
                totals += row
                cells.append(f"{held}: {row[0]}/{row[1]}/{row[2]} of {len(test)}")
            w_all = fit_exponents([p for s in sets for p in sets[s][k]], names, args.lam)
            print(f"  {label:28s} " + "  ".join(cells) + f"  all: {totals[0]}/{totals[1]}/"
                  f"{totals[2]}  exponents (all sets) "
                  + ", ".join(f"{n} {v:.2f}" for n, v in zip(names, w_all)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
