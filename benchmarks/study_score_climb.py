"""Study: does moving the best candidates to the top of the selector's own score nearby help?

Offline, not shipped (docs/experiments.md, "Climbing the selector's score"). Each case runs
``estimate()`` with K references (the default estimator, ``fused+color``). Its three best
different answers (hypotheses more than 0.1 d apart on the fused reference points on average,
as for ``PoseEstimate.margin``) each climb the ``fused+color`` score by steepest ascent over 12
moves: a turn about each query-camera axis through the fused points' centre and a shift along
each axis, both signs, at 3, 1.5 and 0.75 degrees with shifts of 1.5, 0.75 and 0.4 % of the
diameter, up to four steps a scale. The best climbed score chooses.

Prints ADD(-S) recall at 0.1 d of the shipped choice, the climbed choice and the oracle (with and
without the climbed poses), the cases won and lost, and for the right candidates how often the
climb moved them away from the truth and above the true pose's own score::

    python benchmarks/study_score_climb.py bench_out/dev7/cases/<hash> --refs 8
"""

from __future__ import annotations

import math
import sys

import numpy as np
from _study import case_paths, error_d, print_recall_rows, study_parser
from tqdm import tqdm

from coordar.bench.cases import BenchCase
from coordar.errors import EstimationError
from coordar.estimator import PoseEstimator
from coordar.geometry.roc import estimate_diameter
from coordar.geometry.transforms import axis_angle_to_matrix
from coordar.metrics.pose_error import add
from coordar.selection.fused_color import fused_color_scores
from coordar.selection.surface import fused_reference_surface
from coordar.types import Hypothesis

#: (turn in degrees, shift as a fraction of the diameter) of each scale, coarse to fine.
SCALES = ((3.0, 0.015), (1.5, 0.0075), (0.75, 0.004))
STEPS_PER_SCALE = 4
CANDIDATES = 3


def neighbours(T_cam_obj: np.ndarray, centre_obj: np.ndarray, turn_deg: float,
               shift_m: float) -> list[np.ndarray]:
    """The 12 moves of a pose: turned by +-``turn_deg`` about each camera axis through the
    object point ``centre_obj`` (metres), and shifted by +-``shift_m`` along each axis."""
    centre_cam = T_cam_obj[:3, :3] @ centre_obj + T_cam_obj[:3, 3]
    moved = []
    for axis in np.eye(3):
        for sign in (1.0, -1.0):
            R = axis_angle_to_matrix(axis, sign * math.radians(turn_deg))
            turned = np.eye(4)
            turned[:3, :3] = R @ T_cam_obj[:3, :3]
            turned[:3, 3] = R @ (T_cam_obj[:3, 3] - centre_cam) + centre_cam
            shifted = T_cam_obj.copy()
            shifted[:3, 3] += sign * shift_m * axis
            moved += [turned, shifted]
    return moved


def climb(T_cam_obj: np.ndarray, score, centre_obj: np.ndarray, diameter: float
          ) -> tuple[np.ndarray, float]:
    """Steepest ascent of ``score`` (a function of a list of poses, giving their scores) from
    ``T_cam_obj`` over :data:`SCALES`; returns the pose reached and its score."""
    best = float(score([T_cam_obj])[0])
    for turn_deg, shift in SCALES:
        for _ in range(STEPS_PER_SCALE):
            moved = neighbours(T_cam_obj, centre_obj, turn_deg, shift * diameter)
            scores = score(moved)
            j = int(np.argmax(scores))
            if scores[j] <= best:
                break
            T_cam_obj, best = moved[j], float(scores[j])
    return T_cam_obj, best


def main() -> int:
    parser = study_parser(__doc__)
    args = parser.parse_args()
    est = PoseEstimator.from_pretrained(args.checkpoint)
    rows: dict[str, list[bool]] = {}
    moved_away, above_truth, n_right = 0, 0, 0
    for p in tqdm(case_paths(args), desc="cases"):
        case = BenchCase.load(p)
        query, refs = case.query, list(case.references[:args.refs])

        try:
            result = est.estimate(query, refs)
        except EstimationError:
            for name in ("shipped fused+color", "climbed", "oracle", "oracle with climbed"):
                rows.setdefault(name, []).append(False)
            continue
        surface = fused_reference_surface(refs, shading_free=True)
        d = estimate_diameter(query.depth, query.mask, query.K)
        points = surface[0][::max(1, len(surface[0]) // 1000)]

        def score(poses: list[np.ndarray]) -> np.ndarray:
            return fused_color_scores(
                [Hypothesis(T, reference_index=0, inlier_ratio=1.0, token_confidence=1.0)
                 for T in poses], query, refs, surface)

        ranked = sorted(result.hypotheses, key=lambda h: -h.score)
        starts: list[np.ndarray] = []
        for h in ranked:
            if all(add(h.T_cam_obj[:3, :3], h.T_cam_obj[:3, 3], T[:3, :3], T[:3, 3], points)
                   > 0.1 * d for T in starts):
                starts.append(h.T_cam_obj)
            if len(starts) == CANDIDATES:
                break
        climbed = [climb(T, score, surface[0].mean(axis=0), d) for T in starts]
        errors_before = [error_d(case, T) for T in starts]
        errors_after = [error_d(case, T) for T, _ in climbed]
        truth_score = float(score([case.T_cam_obj_gt])[0])
        for (_, s), e0, e1 in zip(climbed, errors_before, errors_after):
            if e0 < 0.1:
                n_right += 1
                moved_away += e1 > e0
                above_truth += s > truth_score
        chosen = int(np.argmax([s for _, s in climbed]))
        rows.setdefault("shipped fused+color", []).append(errors_before[0] < 0.1)
        rows.setdefault("climbed", []).append(errors_after[chosen] < 0.1)
        rows.setdefault("oracle", []).append(any(error_d(case, h.T_cam_obj) < 0.1
                                                 for h in result.hypotheses))
        rows.setdefault("oracle with climbed", []).append(
            rows["oracle"][-1] or min(errors_after) < 0.1)
    print_recall_rows(rows, f"{len(rows['oracle'])} cases, {args.refs} refs")
    shipped, mine = np.array(rows["shipped fused+color"]), np.array(rows["climbed"])
    print(f"climbed against shipped: +{int(np.sum(mine & ~shipped))} "
          f"-{int(np.sum(shipped & ~mine))}")
    print(f"right candidates climbed: {n_right}; moved away from the truth: {moved_away}; "
          f"ended above the true pose's score: {above_truth}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
