"""Benchmark cases from a BOP-format dataset, and their estimates as a BOP19 results file.

The protocol (the BOP datasets carry no references, so one is stated here):

- The *reference pool* of an object is its ground-truth instances over the whole split, in
  ``(scene_id, im_id, gt_idx)`` order, whose visible fraction is at least ``min_visib_fract``.
- One reference (``refs=1``): the first instance of the pool, i.e. the first frame of the first
  scene in which the object is seen well enough. K references: K instances spread evenly over
  the pool (``round(linspace(0, n - 1, K))``: the first, the last and between), the first of
  them the single reference of the single-reference rows.
- The *queries* are every other instance of the object with at least that visible fraction,
  and, when the split has a ``*_targets_bop19.json``, only those of its target images and
  objects. An object with no instance left for a query gives no case.
- Cases are numbered in ``(scene_id, im_id, gt_idx)`` order of their query; ``pairs`` keeps that
  many spread evenly over them.

Views: the frame's RGB, its depth in metres, the instance's visible mask (``mask_visib/``, or
the full silhouette ``mask/`` with ``visible_masks=False``) and the intrinsics; references carry
their ground-truth ``T_cam_obj``. The metrics use the dataset's model (millimetres read as
such), its ``models_info.json`` diameter and its symmetry flag (any listed symmetry: ADD-S).
"""

from __future__ import annotations

from collections import OrderedDict
from dataclasses import dataclass

import numpy as np

from coordar.bench.cases import BenchCase
from coordar.bop.dataset import BopAnnotation, BopDataset
from coordar.bop.results import BopEstimate
from coordar.errors import InputError
from coordar.geometry.surface import sample_surface
from coordar.types import RGBDView

#: Model points per object for ADD, ADD-S, MSSD and MSPD (as the rendered cases have).
MODEL_POINTS = 2048
#: An instance counts as occluded (``BenchCase.occluded``) below this visible fraction.
OCCLUDED_BELOW = 0.95


@dataclass(frozen=True)
class BopProtocol:
    """How references and queries are chosen (see the module docstring).

    Attributes:
        refs: references per case, K >= 1.
        min_visib_fract: fewest visible fraction of a reference or a query.
        visible_masks: views carry ``mask_visib`` (default) or the full ``mask``.
        use_targets: restrict queries to the split's BOP19 targets when it has them.
    """

    refs: int = 1
    min_visib_fract: float = 0.3
    visible_masks: bool = True
    use_targets: bool = True

    def __post_init__(self) -> None:
        if int(self.refs) != self.refs or self.refs < 1:
            raise InputError(f"refs: expected an integer >= 1, got {self.refs}")
        if not 0.0 <= self.min_visib_fract <= 1.0:
            raise InputError(f"min_visib_fract: must lie in [0, 1], got {self.min_visib_fract}")


@dataclass(frozen=True)
class CasePlan:
    """Which instances make case ``case_id``: a query and its references (first = single)."""

    case_id: int
    obj_id: int
    query: BopAnnotation
    references: tuple[BopAnnotation, ...]


def spread(n: int, k: int) -> list[int]:
    """``min(k, n)`` distinct indices in ``[0, n)`` spread evenly, first and last included."""
    if n <= 0 or k <= 0:
        return []
    return sorted(set(np.round(np.linspace(0, n - 1, min(k, n))).astype(int).tolist()))


def plan_cases(dataset: BopDataset, protocol: BopProtocol) -> tuple[list[CasePlan], dict]:
    """Every case of the protocol, in query order, and what was left out (counts by reason)."""
    def visible(a: BopAnnotation) -> bool:
        return a.visib_fract is None or a.visib_fract >= protocol.min_visib_fract

    targets = dataset.targets() if protocol.use_targets else None
    target_keys = (None if targets is None else
                   {(int(t["scene_id"]), int(t["im_id"]), int(t["obj_id"])) for t in targets})
    pools: dict[int, list[BopAnnotation]] = {}
    for a in dataset.annotations:
        if visible(a):
            pools.setdefault(a.obj_id, []).append(a)
    references = {obj: tuple(pool[i] for i in spread(len(pool), protocol.refs))
                  for obj, pool in pools.items()}
    ref_keys = {a.key for refs in references.values() for a in refs}
    skipped = {"below_min_visib": 0, "not_a_target": 0, "objects_without_query": 0}
    queries = []
    for a in dataset.annotations:
        if not visible(a):
            skipped["below_min_visib"] += 1
        elif target_keys is not None and (a.scene_id, a.im_id, a.obj_id) not in target_keys:
            skipped["not_a_target"] += 1
        elif a.key not in ref_keys:
            queries.append(a)
    plans = [CasePlan(i, q.obj_id, q, references[q.obj_id]) for i, q in enumerate(queries)]
    skipped["objects_without_query"] = len(set(pools) - {p.obj_id for p in plans})
    return plans, skipped


class BopCaseSource:
    """The cases of a BOP split, built on demand from its files.

    Args:
        dataset: the opened split. protocol: how references and queries are chosen.
        pairs: keep this many cases spread evenly over the protocol's (None: all).
    """

    def __init__(self, dataset: BopDataset, protocol: BopProtocol, pairs: int | None = None):
        self.dataset, self.protocol = dataset, protocol
        plans, self.skipped = plan_cases(dataset, protocol)
        if not plans:
            raise InputError(f"{dataset.root}: no case for the protocol (no object has a "
                             f"query beside its references at visible fraction >= "
                             f"{protocol.min_visib_fract}; left out: {self.skipped})")
        self.total = len(plans)
        if pairs is not None:
            plans = [plans[i] for i in spread(len(plans), pairs)]
        self.plans = {p.case_id: p for p in plans}
        self._points: dict[int, np.ndarray] = {}
        self._refs: OrderedDict[int, tuple[RGBDView, ...]] = OrderedDict()

    @property
    def case_ids(self) -> list[int]:
        return list(self.plans)

    def _view(self, a: BopAnnotation, posed: bool) -> RGBDView:
        frame = self.dataset.frame(a.scene_id, a.im_id)
        mask = self.dataset.mask(a, visible=self.protocol.visible_masks)
        return RGBDView(frame.rgb, frame.depth_m, mask, frame.K,
                        T_cam_obj=a.T_cam_model if posed else None,
                        T_world_cam=frame.T_world_cam)

    def _references(self, plan: CasePlan) -> tuple[RGBDView, ...]:
        refs = self._refs.get(plan.obj_id)
        if refs is None:  # a few objects' reference views kept: cases come grouped by image
            refs = tuple(self._view(a, posed=True) for a in plan.references)
            self._refs[plan.obj_id] = refs
            while len(self._refs) > 8:
                self._refs.popitem(last=False)
        return refs

    def get(self, case_id: int) -> BenchCase:
        """The case (raises :class:`InputError` when its files cannot make valid views)."""
        plan = self.plans.get(case_id)
        if plan is None:
            raise InputError(f"case_id: {case_id} is not a case of this run")
        model = self.dataset.model(plan.obj_id)
        if plan.obj_id not in self._points:
            self._points[plan.obj_id] = sample_surface(
                model.vertices_m, model.faces, MODEL_POINTS, np.random.default_rng(0))
        q = plan.query
        visib = 1.0 if q.visib_fract is None else min(max(q.visib_fract, 0.0), 1.0)
        return BenchCase(
            case_id=case_id, object_name=self.dataset.names[plan.obj_id],
            diameter_m=model.diameter_m, symmetric=model.symmetric,
            model_points=self._points[plan.obj_id], mesh_vertices=model.vertices_m,
            mesh_triangles=model.faces, query=self._view(q, posed=False),
            T_cam_obj_gt=q.T_cam_model, references=self._references(plan), single_ref_index=0,
            visib_fract=visib, occluded=visib < OCCLUDED_BELOW,
            meta={"scene_id": q.scene_id, "im_id": q.im_id, "gt_idx": q.gt_idx,
                  "obj_id": q.obj_id, "references": [list(a.key) for a in plan.references]})

    def config(self) -> dict:
        """What identifies this run's cases (for ``run_config.json``)."""
        import os

        p = self.protocol
        return {"bop": os.path.abspath(self.dataset.root), "split": self.dataset.split,
                "models": os.path.basename(self.dataset.models_dir),
                "protocol": {"refs": p.refs, "min_visib_fract": p.min_visib_fract,
                             "masks": "mask_visib" if p.visible_masks else "mask",
                             "targets": p.use_targets and self.dataset.targets() is not None,
                             "references": "first instance of each object; K spread evenly "
                                           "over its instances"},
                "cases_total": self.total, "left_out": self.skipped}


def bop_estimates(records: list[dict], plans: dict[int, CasePlan]) -> dict[tuple, list]:
    """Per variant ``(method, steps, refs, selector)``, its answers as :class:`BopEstimate` s.

    ``score`` is the answer's confidence (1 when the method gives none); ``time_s`` is the
    variant's time summed over every estimate of the same image, so all lines of an image
    carry the same time, as BOP19 asks. Misses give no line.
    """
    by_variant: dict[tuple, list[dict]] = {}
    for r in records:
        if r["case_id"] in plans:
            by_variant.setdefault((r["method"], r["steps"], r["refs"], r["selector"]),
                                  []).append(r)
    out = {}
    for key, recs in by_variant.items():
        image_s: dict[tuple[int, int], float] = {}
        for r in recs:
            q = plans[r["case_id"]].query
            image_s[(q.scene_id, q.im_id)] = image_s.get((q.scene_id, q.im_id), 0.0) + \
                r["ms"] / 1e3
        ests = []
        for r in sorted(recs, key=lambda r: plans[r["case_id"]].query.key):
            if r["T_est"] is None:
                continue
            q = plans[r["case_id"]].query
            score = r["confidence"] if r["confidence"] is not None else 1.0
            ests.append(BopEstimate(q.scene_id, q.im_id, q.obj_id, float(score),
                                    np.asarray(r["T_est"], dtype=np.float64),
                                    image_s[(q.scene_id, q.im_id)]))
        out[key] = ests
    return out
