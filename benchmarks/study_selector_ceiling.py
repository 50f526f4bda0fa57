"""Study: could any selector that reads the query's depth pick better, given a perfect model?

A ceiling study, ground truth by design. Each case runs ``estimate()`` with K references (the
default estimator). Its distinct hypotheses are then scored by how well the object's TRUE mesh,
ray-cast at each pose into the query camera, explains the query's depth: the fraction of the
query's masked pixels whose depth the rendered depth matches within ``tol`` of the diameter,
times one minus the fraction of rendered pixels that the query saw past (outside its mask,
surface observed more than ``tol`` behind the rendered one). Read three ways:

- ``true mesh``: the best-scored hypothesis as it is;
- ``true mesh + ICP``: every distinct hypothesis first refined by point-to-plane ICP of the
  query's points onto the true model's points (5 %, 2 %, 1 % of the diameter), then scored;
- for the shipped selector's misses with a right hypothesis on offer, whether the true pose
  itself scores above the chosen one (the query's depth tells them apart).

Prints ADD(-S) recall at 0.1 d per row, beside the shipped ``fused+color`` and the oracle::

    python benchmarks/study_selector_ceiling.py bench_out/s12/cases/<hash> --refs 8
"""

from __future__ import annotations

import sys

import numpy as np
from _study import case_paths, distinct_pool, error_d, print_recall_rows, study_parser
from tqdm import tqdm

from coordar.bench.cases import BenchCase
from coordar.estimator import PoseEstimator
from coordar.geometry.transforms import invert
from coordar.metrics.render import MeshDepthRenderer
from coordar.pose.icp import icp_refine_batch, surface_normals
from coordar.selection.surface import query_points
from coordar.types import RGBDView

ICP_STAGES = (0.05, 0.02, 0.01)


def depth_explained(renderer: MeshDepthRenderer, T_cam_obj: np.ndarray, query: RGBDView,
                    tol_m: float) -> float:
    """Inlier fraction of the query's masked depth x (1 - seen-past fraction of the rendering),
    ray-cast on a window three times the mask's box (enough for any pose near the object)."""
    ys, xs = np.nonzero(query.mask)
    H, W = query.shape
    bw, bh = np.ptp(xs) + 1, np.ptp(ys) + 1
    x0, x1 = max(xs.min() - bw, 0), min(xs.max() + bw + 1, W)
    y0, y1 = max(ys.min() - bh, 0), min(ys.max() + bh + 1, H)
    K = query.K.copy()
    K[0, 2] -= x0
    K[1, 2] -= y0
    rendered = renderer.render(T_cam_obj, K, x1 - x0, y1 - y0)
    depth, mask = query.depth[y0:y1, x0:x1], query.mask[y0:y1, x0:x1]
    observed_object = mask & (depth > 0)
    hit = rendered > 0
    inliers = observed_object & hit & (np.abs(rendered - depth) < tol_m)
    seen_past = hit & ~mask & (depth > 0) & (depth > rendered + tol_m)
    return (inliers.sum() / max(observed_object.sum(), 1)) * (1 - seen_past.sum() / max(hit.sum(), 1))


def refine_onto(model_points: np.ndarray, poses: list[np.ndarray], query: RGBDView,
                d: float) -> list[np.ndarray]:
    """Each pose refined by point-to-plane ICP of 3,000 query points onto ``model_points``
    (object frame, m), at ``ICP_STAGES`` of the diameter ``d`` (m) in turn."""
    points, normals = query_points(query, 3000), surface_normals(model_points, d)
    starts = np.array([invert(T) for T in poses])
    for fraction in ICP_STAGES:
        starts = icp_refine_batch(points, model_points, normals, starts, d,
                                  max_distance_fraction=fraction)
    return [invert(T) for T in starts]


def main() -> int:
    parser = study_parser(__doc__)
    parser.add_argument("--tol", type=float, default=0.05, help="depth tolerance, x diameter")
    args = parser.parse_args()
    est = PoseEstimator.from_pretrained(args.checkpoint)
    rows: dict[str, list[bool]] = {}
    told_apart: list[bool] = []
    for p in tqdm(case_paths(args), desc="cases"):
        case = BenchCase.load(p)
        query = case.query

        def right(T: np.ndarray) -> bool:
            return error_d(case, T) < 0.1

        pool = distinct_pool(est, case, args.refs)
        if pool is None:
            for name in ("shipped fused+color", "oracle", "true mesh", "true mesh + ICP"):
                rows.setdefault(name, []).append(False)
            continue
        poses, _, d = pool  # poses[0]: the shipped choice
        ok = [right(T) for T in poses]
        renderer = MeshDepthRenderer(case.mesh_vertices, case.mesh_triangles)
        tol = args.tol * case.diameter_m
        scores = [depth_explained(renderer, T, query, tol) for T in poses]
        refined = refine_onto(case.model_points, poses, query, d)
        refined_scores = [depth_explained(renderer, T, query, tol) for T in refined]
        rows.setdefault("shipped fused+color", []).append(ok[0])
        rows.setdefault("oracle", []).append(any(ok))
        rows.setdefault("true mesh", []).append(ok[int(np.argmax(scores))])
        rows.setdefault("true mesh + ICP", []).append(right(refined[int(np.argmax(refined_scores))]))
        if any(ok) and not ok[0]:
            told_apart.append(depth_explained(renderer, case.T_cam_obj_gt, query, tol) > scores[0])
    print_recall_rows(rows, f"{len(rows['oracle'])} cases, {args.refs} refs")
    print(f"shipped misses with a right pose on offer: {len(told_apart)}; the true pose scores "
          f"above the chosen one in {sum(told_apart)}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
