"""Running pose estimators over benchmark cases and scoring every answer.

A :class:`MethodRunner` wraps anything with ``estimate(query, references, selector=...) ->
PoseEstimate`` (``PoseEstimator``, the ground-truth-ROC ceilings plugged into it,
``O3DRegistration``). Per case it makes

- one single-reference estimate from ``case.single_reference`` (row ``refs=1``,
  ``selector="single"``), and, when the case has K > 1 references,
- one K-reference estimate whose hypotheses (one per reference) are then chosen among by every
  selector of the runner (rows ``refs=K``, ``selector=miou|confidence|...|oracle``), so the
  selectors compare on the very same hypotheses. The ``oracle`` row is the benchmark's own
  choice among them with the case's ground truth (:func:`coordar.bench.oracles.oracle_select`):
  no estimator ever sees the truth.

Timing (``ms``): wall time of the estimate call; a K-reference selector's time is the time of
the estimate made with the runner's cheap selector (``confidence`` or o3d's ``fitness``, which
cost nothing) plus the time that selector took on the hypotheses.

A failed estimate (``EstimationError`` or another ``ValueError`` from the inputs) is a miss with
its reason recorded, never a crash. :class:`CaseEvaluator` turns an answer into
:class:`~coordar.metrics.PoseErrors` (ADD, ADD-S, MSSD, MSPD and VSD); :func:`make_record`
into one JSON-safe per-case record, the unit that :mod:`coordar.bench.report` aggregates.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, replace
from typing import Any, Callable, Iterable

import numpy as np

from coordar.bench.cases import BenchCase
from coordar.bench.oracles import oracle_select
from coordar.errors import InputError
from coordar.geometry.roc import estimate_diameter
from coordar.geometry.transforms import transform_points
from coordar.metrics import BOP19_VSD_TAUS, MeshDepthRenderer, PoseErrors, evaluate_pose, vsd
from coordar.selection import select
from coordar.selection.margin import selection_margin
from coordar.selection.surface import fused_reference_cloud

#: Selectors of the K-reference rows, in row order (``fitness`` only for o3d; ``oracle`` is the
#: bench's choice with the ground truth, :func:`choose`).
COORDAR_SELECTORS = ("miou", "fused", "fused+color", "confidence", "miou+confidence", "oracle")
O3D_SELECTORS = ("fitness", "miou", "fused", "fused+color", "confidence", "miou+confidence",
                 "oracle")
SINGLE = "single"


@dataclass(frozen=True)
class Variant:
    """One row of the results: a method at some steps, with some references and selector."""

    method: str
    steps: int | None
    refs: int
    selector: str

    @property
    def key(self) -> tuple:
        return (self.method, self.steps, self.refs, self.selector)


@dataclass
class Outcome:
    """One answer: the estimated pose (None = miss), its cost and where it came from."""

    T_est: np.ndarray | None
    ms: float
    reference_index: int | None = None
    confidence: float | None = None
    margin: float | None = None
    error: str | None = None


class MethodRunner:
    """Runs one estimator single- and K-reference on cases.

    Args:
        name: method name in the results (``coordar``, ``o3d``, ``gt-roc``, ...).
        estimator: has ``estimate(query, references, selector=)``.
        steps: generation steps of this run (None for methods without steps).
        selectors: K-reference selectors, in row order.
        cheap_selector: the selector passed to ``estimate`` for the K-reference call.
        ground_truth_net: a :class:`~coordar.bench.oracles.GroundTruthRocNet` inside ``estimator``
            (the ceilings): it is given the case's ground truth before every call.
        single_selector: the selector of the single-reference call, when one reference makes
            several hypotheses (virtual views); None = ``cheap_selector``.
        single_only: run the single-reference row only.
    """

    def __init__(self, name: str, estimator: Any, steps: int | None = None,
                 selectors: tuple[str, ...] = COORDAR_SELECTORS,
                 cheap_selector: str = "confidence", ground_truth_net: Any = None,
                 single_selector: str | None = None, single_only: bool = False):
        if not name:
            raise InputError("name: a method needs a name")
        self.name, self.estimator, self.steps = name, estimator, steps
        self.selectors, self.cheap_selector = tuple(selectors), cheap_selector
        self.ground_truth_net = ground_truth_net
        self.single_selector = single_selector or cheap_selector
        self.single_only = single_only

    def variants(self, k: int) -> list[Variant]:
        """The rows this runner fills for cases with ``k`` references."""
        out = [Variant(self.name, self.steps, 1, SINGLE)]
        if k > 1 and not self.single_only:
            out += [Variant(self.name, self.steps, k, s) for s in self.selectors]
        return out

    def run(self, case: BenchCase) -> list[tuple[Variant, Outcome]]:
        """Every variant's outcome on ``case`` (single reference first)."""
        out = [(Variant(self.name, self.steps, 1, SINGLE),
                self._single(case))]
        if case.k > 1 and not self.single_only:
            out += self._multi(case)
        return out

    # -- internals ---------------------------------------------------------------------
    def _estimate(self, case: BenchCase, refs: list, selector: str):
        if self.ground_truth_net is not None:
            self.ground_truth_net.set_ground_truth(case.T_cam_obj_gt)
        return self.estimator.estimate(case.query, refs, selector=selector)

    def _single(self, case: BenchCase) -> Outcome:
        t0 = time.perf_counter()
        try:
            est = self._estimate(case, [case.single_reference], self.single_selector)
        except ValueError as exc:  # EstimationError / InputError: a miss, with its reason
            return Outcome(None, (time.perf_counter() - t0) * 1e3, error=_reason(exc))
        return Outcome(est.T_cam_obj, (time.perf_counter() - t0) * 1e3,
                       reference_index=case.single_ref_index, confidence=est.confidence,
                       margin=_finite_or_none(est.margin))

    def _multi(self, case: BenchCase) -> list[tuple[Variant, Outcome]]:
        refs = list(case.references)
        variants = [Variant(self.name, self.steps, case.k, s) for s in self.selectors]
        t0 = time.perf_counter()
        try:
            est = self._estimate(case, refs, self.cheap_selector)
        except ValueError as exc:
            ms = (time.perf_counter() - t0) * 1e3
            return [(v, Outcome(None, ms, error=_reason(exc))) for v in variants]
        base_ms = (time.perf_counter() - t0) * 1e3
        # what the margin measures "a different answer" on: the references' fused points
        cloud = fused_reference_cloud(refs)
        diameter = estimate_diameter(case.query.depth, case.query.mask, case.query.K)
        out = []
        for v in variants:
            t1 = time.perf_counter()
            hyps = [replace(h) for h in est.hypotheses]  # select() scores in place
            try:
                best = choose(hyps, case.query, refs, v.selector,
                              ground_truth=(case.T_cam_obj_gt, case.model_points))
            except ValueError as exc:
                out.append((v, Outcome(None, base_ms, error=_reason(exc))))
                continue
            h = hyps[best]
            margin = None if v.selector == "oracle" else selection_margin(
                hyps, best, cloud, diameter)
            out.append((v, Outcome(h.T_cam_obj, base_ms + (time.perf_counter() - t1) * 1e3,
                                   reference_index=h.reference_index,
                                   confidence=_finite_or_none(h.score), margin=margin)))
        return out


def choose(hypotheses: list, query, references: list, selector: str,
           ground_truth: tuple[np.ndarray, np.ndarray] | None) -> int:
    """Index of the hypothesis ``selector`` keeps (scores set in place).

    ``fitness`` is the classical registration choice (the ICP fitness that ``O3DRegistration``
    stores as ``inlier_ratio``); ``oracle`` the smallest ADD against ``ground_truth``
    (``(T_cam_obj_gt, model_points)``, :func:`coordar.bench.oracles.oracle_select`), the only
    choice that reads it; every other name goes to :func:`coordar.selection.select`, with all
    the references.
    """
    if not hypotheses:
        raise InputError("hypotheses: empty")
    if selector == "fitness":
        scores = [h.inlier_ratio for h in hypotheses]
        for h, s in zip(hypotheses, scores):
            h.score = float(s)
        return int(np.argmax(scores))
    if selector == "oracle":
        if ground_truth is None:
            raise InputError("ground_truth: the oracle needs (T_cam_obj_gt, model_points)")
        return oracle_select(hypotheses, *ground_truth)
    return select(hypotheses, query, references, selector)


def _reason(exc: Exception) -> str:
    return f"{type(exc).__name__}: {exc}"[:500]


def _finite_or_none(x) -> float | None:
    return float(x) if x is not None and math.isfinite(float(x)) else None


# -- scoring --------------------------------------------------------------------------------
class CaseEvaluator:
    """Errors of answers on a case; the VSD raycaster is built once per object.

    VSD is computed in the image window that holds both projected meshes (estimate and ground
    truth), with the intrinsics shifted to the window: outside it both renderings are empty, so
    the result equals the full-frame VSD (checked by the tests) at a fraction of the cost. The
    MSPD thresholds keep the full image width (BOP: width / 640). Errors of identical poses on
    the same case are computed once.
    """

    def __init__(self) -> None:
        self._renderers: dict[str, MeshDepthRenderer] = {}
        self._memo_case: int | None = None
        self._memo: dict[bytes, PoseErrors] = {}

    def renderer(self, case: BenchCase) -> MeshDepthRenderer:
        r = self._renderers.get(case.object_name)
        if r is None:
            r = MeshDepthRenderer(case.mesh_vertices, case.mesh_triangles)
            self._renderers[case.object_name] = r
        return r

    def evaluate(self, case: BenchCase, T_est: np.ndarray | None) -> PoseErrors:
        if self._memo_case != id(case):
            self._memo_case, self._memo = id(case), {}
        key = b"none" if T_est is None else np.asarray(T_est, np.float64).tobytes()
        if key not in self._memo:
            self._memo[key] = self._evaluate(case, T_est)
        return self._memo[key]

    def _evaluate(self, case: BenchCase, T_est: np.ndarray | None) -> PoseErrors:
        H, W = case.query.shape
        errors = evaluate_pose(T_est, case.T_cam_obj_gt, case.model_points, case.diameter_m,
                               symmetric=bool(case.symmetric), K=case.query.K, image_width=W)
        if T_est is None:
            return replace(errors, vsd=np.ones(len(BOP19_VSD_TAUS)))  # a miss at every tau
        x0, y0, x1, y1 = _window(case, T_est, W, H)
        K = case.query.K.copy()
        K[0, 2] -= x0
        K[1, 2] -= y0
        errs = vsd(T_est[:3, :3], T_est[:3, 3], case.T_cam_obj_gt[:3, :3],
                   case.T_cam_obj_gt[:3, 3], case.query.depth[y0:y1, x0:x1], K,
                   self.renderer(case), case.diameter_m)
        return replace(errors, vsd=errs)


def _window(case: BenchCase, T_est: np.ndarray, W: int, H: int) -> tuple[int, int, int, int]:
    """(x0, y0, x1, y1) pixel window holding both projected meshes (the frame as a fallback)."""
    lo, hi = np.array([np.inf, np.inf]), np.array([-np.inf, -np.inf])
    for T in (T_est, case.T_cam_obj_gt):
        pts = transform_points(T, case.mesh_vertices)  # (V, 3) camera frame
        if (pts[:, 2] <= 1e-3).any():  # a vertex at or behind the camera: no bounded image
            return 0, 0, W, H
        uv = pts[:, :2] / pts[:, 2:3] * np.diag(case.query.K)[:2] + case.query.K[:2, 2]
        lo, hi = np.minimum(lo, uv.min(axis=0)), np.maximum(hi, uv.max(axis=0))
    x0, y0 = (int(np.clip(np.floor(v) - 2, 0, n)) for v, n in zip(lo, (W, H)))
    x1, y1 = (int(np.clip(np.ceil(v) + 3, 0, n)) for v, n in zip(hi, (W, H)))
    if x1 - x0 < 1 or y1 - y0 < 1:
        return 0, 0, W, H
    return x0, y0, x1, y1


def make_record(case: BenchCase, variant: Variant, outcome: Outcome, errors: PoseErrors
                ) -> dict:
    """One JSON-safe per-case record (``inf`` errors stored as null)."""
    return {
        "case_id": int(case.case_id), "object": case.object_name,
        "method": variant.method, "steps": variant.steps, "refs": variant.refs,
        "selector": variant.selector,
        "rot_deg": case.rot_deg, "view_deg": case.view_deg,
        "visib_fract": float(case.visib_fract),
        "occluded": bool(case.occluded), "diameter_m": float(case.diameter_m),
        "symmetric": bool(case.symmetric), "image_width": int(case.query.shape[1]),
        "ok": outcome.T_est is not None, "error": outcome.error, "ms": float(outcome.ms),
        "reference_index": outcome.reference_index, "confidence": outcome.confidence,
        "margin": outcome.margin,
        "add_m": _finite_or_none(errors.add_m), "adds_m": _finite_or_none(errors.adds_m),
        "mssd_m": _finite_or_none(errors.mssd_m), "mspd_px": _finite_or_none(errors.mspd_px),
        "vsd": [float(v) for v in errors.vsd] if errors.vsd is not None else None,
        "T_est": None if outcome.T_est is None else np.asarray(outcome.T_est).tolist(),
        "T_gt": case.T_cam_obj_gt.tolist(),
    }


def run_cases(cases: Iterable[BenchCase], methods: list[MethodRunner],
              on_record: Callable[[dict], None] | None = None,
              done: set[tuple] = frozenset(), evaluator: CaseEvaluator | None = None
              ) -> list[dict]:
    """Run every method on every case; return (and hand to ``on_record``) the new records.

    Args:
        cases: an iterable (lazy is best: cases are large) of :class:`BenchCase`.
        methods: the runners, in row order.
        on_record: called with each record as soon as it exists (e.g. append to a JSONL file).
        done: ``(case_id, *variant.key)`` already recorded; a method whose every variant on a
            case is done is not run again on it (``--resume``).
    """
    evaluator = evaluator or CaseEvaluator()
    records = []
    for case in cases:
        for m in methods:
            if all((case.case_id, *v.key) in done for v in m.variants(case.k)):
                continue
            for variant, outcome in m.run(case):
                rec = make_record(case, variant, outcome, evaluator.evaluate(case, outcome.T_est))
                records.append(rec)
                if on_record is not None:
                    on_record(rec)
    return records
