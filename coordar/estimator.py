"""``PoseEstimator``: RGB-D views in, :class:`~coordar.types.PoseEstimate` out.

The pipeline in order: zoom-in crops of the query and every reference, one batched network pass
predicting the query's ROC map from each, a robust rigid fit per map, one batched ICP of every
fit onto the fused surface of all references (each kept only where it improves the geometric
consistency score); with one reference the same again for its virtual views; the symmetry flips
of the best distinct hypotheses for the colour-aware selector; then the selector among them
all. The search is staged: the hypotheses are scored after each stage, the next stage runs only
when none is clearly right (``EstimatorConfig.early_stop_score``), and only the best are turned.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from functools import cached_property
from pathlib import Path

import numpy as np

from coordar.errors import EstimationError, InputError
from coordar.geometry.roc import RocFrame, estimate_diameter
from coordar.geometry.transforms import invert
from coordar.pose.flips import (
    check_flip_axes, distinct_poses, flipped_poses, principal_flips,
)
from coordar.pose.icp import (
    ICP_CELL_FRACTION, ICP_DISTANCE_FRACTION, NearestPointGrid, icp_refine_batch, surface_normals,
)
from coordar.pose.ransac import RansacConfig
from coordar.pose.roc_solver import RocSolution, solve_pose_from_roc
from coordar.references import ReferenceSet
from coordar.views.crops import CroppedView, zoom_in
from coordar.selection import check_selector, scorer
from coordar.selection.config import SelectionConfig
from coordar.selection.consistency import fused_scores
from coordar.selection.margin import selection_margin
from coordar.selection.surface import query_points
from coordar.types import Hypothesis, PoseEstimate, RGBDView

#: The checkpoint shipped in the repository (``.safetensors`` weights + ``.json`` config).
SHIPPED_CHECKPOINT = Path(__file__).resolve().parent / "checkpoints" / "coordar_small"


#: Selectors that can tell a pose from its symmetry flip (by the texture): the others see the
#: same silhouette and depth either way round, so the flips only add look-alikes for them
#: (development set, 8 references: ``miou`` 76.7 -> 61.7 % with flips).
FLIP_SELECTORS = ("fused+color",)


@dataclass(frozen=True)
class EstimatorConfig:
    """Runtime knobs of the estimator (none changes the weights).

    Attributes:
        padding: zoom-in crop side as a multiple of the mask box (the training data used 1.4).
        steps: masked-AR generation passes (1 = one shot, up to the 64 tokens).
        schedule: ``cosine`` | ``linear`` number of tokens revealed per pass.
        order: ``random`` | ``raster`` generation order.
        temperature: 0 = argmax (the paper's default), > 0 samples.
        seed: seeds generation order/sampling and RANSAC.
        ransac: the robust fit; its threshold is a fraction of the estimated diameter.
        refine_icp: point-to-plane ICP of the query's points onto the fused points of all
            references after RANSAC, every hypothesis in one batch
            (:func:`coordar.pose.icp.icp_refine_batch`), each refinement kept only where it
            raises the geometric consistency score (``coordar.selection.consistency``):
            ungated ICP helps small rotations and hurts large ones, where it locks onto the
            wrong overlap.
        min_mask_prob: pixels whose decoded mask probability is below this are not used.
        selector: default selector among references (``coordar.selection.SELECTORS``).
        selection: the selectors' tolerances, in units of the diameter
            (:class:`~coordar.selection.config.SelectionConfig`; also those of the ICP gate,
            the confidence and the margin).
        virtual_views: with a single usable reference, this many virtual views of it turned
            by ``virtual_angle_deg``, and two more rolled a quarter turn each way about its
            viewing direction (``coordar.views.virtual``), also go through the network, each
            adding a hypothesis for the selector; 0 = none. Several references already
            surround the object, so they get none.
        virtual_angle_deg: how far the turned virtual views are turned from their reference.
        symmetry_flips: with a selector of ``FLIP_SELECTORS``, every distinct hypothesis also
            goes to the selector turned half-way round axes through the references' surface and
            ICP-refined (``coordar.pose.flips``): near-symmetric objects are often predicted the
            wrong way round, and the colour-aware selector sees which side faces the camera.
        flip_axes: the axes of those half turns, a name of ``coordar.pose.flips.FLIP_AXES``:
            ``cube`` (13: the principal axes of the references' surface and the ten diagonals
            of a cube aligned with them) or ``principal`` (those 3 alone: a quarter of the
            turned poses to fit and score, a few cases less accurate).
        early_stop_score: with the ``fused+color`` selector, the search stops at the first
            stage whose best hypothesis scores at least this: the references alone (network,
            robust fit, gated ICP), then with the virtual views, then the flips. About half the
            one-reference development queries stop after the first stage, 93-100 % of them
            right; 0 = every stage runs (the selector's scores are in [0, 1]).
    """

    padding: float = 1.4
    steps: int = 1
    schedule: str = "cosine"
    order: str = "random"
    temperature: float = 0.0
    seed: int = 0
    ransac: RansacConfig = field(default_factory=RansacConfig)
    refine_icp: bool = True
    min_mask_prob: float = 0.5
    selector: str = "fused+color"
    selection: SelectionConfig = field(default_factory=SelectionConfig)
    virtual_views: int = 4
    virtual_angle_deg: float = 75.0
    symmetry_flips: bool = True
    flip_axes: str = "cube"
    early_stop_score: float = 0.55

    def __post_init__(self) -> None:
        check_flip_axes(self.flip_axes, "flip_axes")
        if not (isinstance(self.early_stop_score, (int, float))
                and 0.0 <= self.early_stop_score <= 1.0):
            raise InputError(
                f"early_stop_score: expected a value in [0, 1], got {self.early_stop_score!r}")


#: Named settings, shared by ``PoseEstimator.from_pretrained(preset=...)``, the command lines'
#: ``--preset`` and the benchmark's methods of the same names:
#:
#: - ``fast``: the network, the robust fit and the gated ICP (no virtual views, no flips);
#: - ``default``: ``EstimatorConfig()``, what ``estimate()`` does with no arguments: the
#:   virtual views (four turned, two rolled) and every distinct hypothesis turned about 13 axes,
#:   each stage only when the one before found no clearly right pose (``early_stop_score``);
#: - ``thorough``: the same search with every stage always.
PRESETS: dict[str, EstimatorConfig] = {
    "fast": EstimatorConfig(virtual_views=0, symmetry_flips=False),
    "default": EstimatorConfig(),
    "thorough": EstimatorConfig(early_stop_score=0.0),
}


#: The network alone: one pass and the robust fit, no ICP, virtual views or flips (the
#: benchmark's ``coordar`` rows, its ceilings and the development studies of the network).
NETWORK_ALONE = EstimatorConfig(refine_icp=False, virtual_views=0, symmetry_flips=False)


def preset_config(name: str, **overrides) -> EstimatorConfig:
    """The :data:`PRESETS` entry ``name`` with ``overrides`` (fields of
    :class:`EstimatorConfig`) applied.

    Raises:
        InputError: an unknown preset name.
    """
    if name not in PRESETS:
        raise InputError(f"preset: unknown {name!r}, choose one of {tuple(PRESETS)}")
    return replace(PRESETS[name], **overrides)


@dataclass
class PairPrediction:
    """The network's output for one reference: crops, ROC map in the reference frame ``S``."""

    query_crop: CroppedView
    reference_crop: CroppedView
    frame: RocFrame
    roc: np.ndarray            # (R, R, 3)
    valid: np.ndarray          # (R, R) bool: predicted mask & query mask & depth
    pixel_confidence: np.ndarray  # (R, R)
    token_confidence: np.ndarray  # (g, g)
    token_ids: np.ndarray      # (g, g)


class _QueryFit:
    """What the ICP steps of one estimate share: the query's points (at most ``max_points``,
    seeded: as accurate as 2,000 on the development sets at half the ICP's cost, and the
    selectors score the full query anyway), the
    references' fused surface ``cloud`` (object frame), its normals and nearest-point grid at
    the query's ``diameter``, each made once, when first needed."""

    def __init__(self, query: RGBDView, posed: list[RGBDView], cloud: np.ndarray,
                 diameter: float, seed: int, max_points: int = 1000):
        self.query, self.posed, self.cloud, self.diameter = query, posed, cloud, diameter
        self.points = query_points(query, max_points, seed)
        # fewer than 3 points leave nothing to fit or no axes to turn about
        self.usable = len(self.points) >= 3 and len(cloud) >= 3

    @cached_property
    def normals(self) -> np.ndarray:
        return surface_normals(self.cloud, self.diameter)

    @cached_property
    def grid(self) -> NearestPointGrid:
        return NearestPointGrid(self.cloud, ICP_CELL_FRACTION * self.diameter,
                                ICP_DISTANCE_FRACTION * self.diameter)


class PoseEstimator:
    """CoordAR pose estimation from one or several posed reference views.

    Example::

        est = PoseEstimator.from_pretrained()
        result = est.estimate(query_view, [ref_view_a, ref_view_b])
        result.T_cam_obj, result.confidence
    """

    def __init__(self, net, config: EstimatorConfig = EstimatorConfig()):
        self.net = net.eval()
        self.config = config

    @classmethod
    def from_pretrained(cls, path: str | Path | None = None, device: str = "cpu",
                        preset: str = "default", **overrides) -> "PoseEstimator":
        """Load the shipped checkpoint (no argument) or another one written by training.

        Args:
            path: checkpoint name (``.safetensors`` / ``.json`` pair), default the shipped one.
            device: torch device for the network.
            preset: a name of :data:`PRESETS` (``fast``, ``default``, ``thorough``).
            **overrides: fields of :class:`EstimatorConfig`, applied to the preset.

        Raises:
            CheckpointError: missing, truncated or mismatched checkpoint files.
            InputError: an unknown preset.
        """
        config = preset_config(preset, **overrides)
        from coordar.nn.model import CoordARNet

        net = CoordARNet.from_checkpoint(SHIPPED_CHECKPOINT if path is None else path, device)
        return cls(net, config)

    def with_config(self, **overrides) -> "PoseEstimator":
        """The same network with other runtime knobs."""
        return PoseEstimator(self.net, replace(self.config, **overrides))

    # --- step 1-3: crops and network ------------------------------------------------------
    def crop(self, view: RGBDView) -> CroppedView:
        return zoom_in(view, self.net.config.resolution, self.config.padding)

    def predict(self, query: RGBDView, references: list[RGBDView | CroppedView],
                encoded=None) -> list[PairPrediction]:
        """Network pass for every (reference, query) pair, batched (the query encoded once); one
        PairPrediction each. A reference already cropped (:meth:`crop`) is used as it is;
        ``encoded``, the network's ``encode_references`` of the cropped references, spares
        encoding them again."""
        q = self.crop(query)
        refs = [r if isinstance(r, CroppedView) else self.crop(r) for r in references]
        c = self.config
        pred = self.net.predict_views(refs if encoded is None else encoded, [q], steps=c.steps,
                                      schedule=c.schedule, order=c.order,
                                      temperature=c.temperature, seed=c.seed)
        out = []
        for i, r in enumerate(refs):
            frame = RocFrame(center=np.asarray(pred.ref_center[i], np.float64),
                             diameter=float(pred.ref_diameter[i]))
            valid = (pred.mask_prob[i] >= c.min_mask_prob) & q.mask & (q.depth > 0)
            out.append(PairPrediction(
                query_crop=q, reference_crop=r, frame=frame, roc=pred.roc[i], valid=valid,
                pixel_confidence=pred.pixel_confidence[i],
                token_confidence=pred.token_confidence[i], token_ids=pred.token_ids[i]))
        return out

    # --- step 4: pose -------------------------------------------------------------------
    def solve(self, pred: PairPrediction, reference: RGBDView) -> RocSolution:
        """The robust fit of one prediction: RANSAC-Umeyama of the query's points onto the
        reference points its ROC map names (``config.ransac``, seeded by ``config.seed``)."""
        return solve_pose_from_roc(
            pred.roc, pred.valid, pred.query_crop.depth, pred.query_crop.K, pred.frame,
            reference.T_cam_obj, weights=pred.pixel_confidence,
            ransac=replace(self.config.ransac, seed=self.config.seed))

    def _stages(self, refs: ReferenceSet, early_stop: bool
                ) -> list[Callable[[], list[tuple[int, int, RGBDView]]]]:
        """What goes through the network, stage by stage, each stage a function that makes its
        ``(reference index, view, posed view)`` list when the search reaches it (rendering the
        virtual views costs about a quarter of a search that stops at the first stage): view 0
        is the reference itself and k >= 1 its virtual views (``config.virtual_views``, for a
        single usable reference only). With ``early_stop`` the virtual views are a second
        stage, else all go in one batch."""
        c = self.config

        def own() -> list[tuple[int, int, RGBDView]]:
            return [(i, 0, refs.views[i]) for i in refs.usable]

        if not (c.virtual_views and len(refs.usable) == 1):
            return [own]

        def virtual() -> list[tuple[int, int, RGBDView]]:
            i = refs.usable[0]
            turned = refs.virtual(i, c.virtual_views, c.virtual_angle_deg)
            return [(i, k + 1, v) for k, v in enumerate(turned)]

        return [own, virtual] if early_stop else [lambda: own() + virtual()]

    def _gated_icp(self, hypotheses: list[Hypothesis], fit: "_QueryFit") -> None:
        """Every hypothesis refined by one batched point-to-plane ICP of the query's points
        onto the references' fused surface, each kept only where it raises the geometric
        consistency score (in place)."""
        if not fit.usable:
            return
        starts = np.array([invert(h.T_cam_obj) for h in hypotheses])  # T_obj_cam
        refined = [invert(T) for T in icp_refine_batch(
            fit.points, fit.cloud, fit.normals, starts, fit.diameter, grid=fit.grid)]
        moved = [replace(h, T_cam_obj=T) for h, T in zip(hypotheses, refined)]
        scores = fused_scores(hypotheses + moved, fit.query, fit.posed, cloud=fit.cloud,
                              config=self.config.selection, diameter=fit.diameter)
        for j, h in enumerate(hypotheses):
            if scores[len(hypotheses) + j] > scores[j]:
                h.T_cam_obj = refined[j]

    def _flips(self, hypotheses: list[Hypothesis], fit: "_QueryFit") -> list[Hypothesis]:
        """Each distinct hypothesis turned about the ``config.flip_axes`` of the references'
        fused surface and ICP-refined on the query's points (``coordar.pose.flips``)."""
        if not fit.usable:
            return []
        flips = principal_flips(fit.cloud, self.config.flip_axes)
        chosen = [hypotheses[i] for i in
                  distinct_poses([h.T_cam_obj for h in hypotheses], fit.diameter)]
        poses = flipped_poses(np.array([h.T_cam_obj for h in chosen]), fit.cloud, fit.points,
                              fit.diameter, fit.normals, flips, fit.grid)
        return [replace(h, T_cam_obj=poses[i * len(flips) + k], flip=k + 1, score=float("nan"))
                for i, h in enumerate(chosen) for k in range(len(flips))]

    # --- step 5: several references -------------------------------------------------------
    def estimate(self, query: RGBDView, references: RGBDView | list[RGBDView] | ReferenceSet,
                 selector: str | None = None) -> PoseEstimate:
        """Estimate ``T_cam_obj`` of the object in ``query`` from posed references.

        Args:
            query: the query view (its ``T_cam_obj`` is ignored).
            references: one view, a list, or a :class:`~coordar.references.ReferenceSet` of
                them; each needs ``T_cam_obj``. Estimating many queries with the same
                references, pass one ``ReferenceSet``: what depends on the references alone is
                then made once (the same estimate, sooner).
            selector: ``fused+color`` (the default) | ``miou`` (the paper's) | ``fused`` |
                ``confidence`` | ``miou+confidence``; None takes ``config.selector``.

        Returns:
            The selected :class:`PoseEstimate`, with every hypothesis and its score.

        Raises:
            InputError: malformed views; EstimationError: no reference gave a hypothesis.
        """
        if not isinstance(query, RGBDView):
            raise InputError(f"query: expected an RGBDView, got {type(query).__name__}")
        refs = references if isinstance(references, ReferenceSet) else ReferenceSet(references)
        selector = check_selector(self.config.selector if selector is None else selector)
        skipped = dict(refs.skipped)
        if not refs.usable:
            raise EstimationError(f"no usable reference: {skipped}")

        timing = {"network": 0.0}
        t0 = time.perf_counter()
        c = self.config
        flip = c.symmetry_flips and selector in FLIP_SELECTORS
        early_stop = selector == "fused+color" and c.early_stop_score > 0
        stages = self._stages(refs, early_stop)
        hypotheses, failures = [], {}
        posed = refs.posed
        # what every later step shares: the query's diameter and the references' fused points
        # (object frame); their colours are the colour-aware selector's, made when it first
        # scores (an estimate left with one hypothesis scores none)
        diameter = estimate_diameter(query.depth, query.mask, query.K)
        surface = refs.surface(c.selection)
        cloud_obj = surface.cloud
        fit = _QueryFit(query, posed, cloud_obj, diameter, c.seed)
        score = scorer(query, posed, selector, surface, c.selection, diameter)
        scored = 0  # hypotheses[:scored] have their selection score

        def score_new() -> None:
            # the hypotheses made since the last scoring (a stage may have added none)
            nonlocal scored
            if scored < len(hypotheses):
                score(hypotheses[scored:])
                scored = len(hypotheses)

        stopped = False
        for n, make_stage in enumerate(stages):
            stage = make_stage()
            t1 = time.perf_counter()
            R = self.net.config.resolution
            crops = [refs.crop(view, R, c.padding) for _, _, view in stage]
            preds = self.predict(query, crops, encoded=refs.encoded(self.net, crops))
            timing["network"] += (time.perf_counter() - t1) * 1e3
            new = []
            for (i, k, view), pred in zip(stage, preds):
                try:
                    sol = self.solve(pred, view)
                except EstimationError as exc:
                    failures.setdefault(i, str(exc))
                    continue
                new.append(Hypothesis(
                    T_cam_obj=sol.T_query_obj, reference_index=i, inlier_ratio=sol.inlier_ratio,
                    token_confidence=float(pred.token_confidence.mean()), roc_map=pred.roc,
                    view=k))
            if c.refine_icp and new:
                self._gated_icp(new, fit)
            hypotheses += new
            if early_stop and hypotheses and (n + 1 < len(stages) or flip):
                # staged: a stage whose best pose is clearly right ends the search
                score_new()
                if max(h.score for h in hypotheses) >= c.early_stop_score:
                    stopped = True
                    break
        made = {h.reference_index for h in hypotheses}
        skipped.update({i: why for i, why in failures.items() if i not in made})
        if not hypotheses:
            raise EstimationError(f"no reference gave a pose hypothesis: {skipped}")
        if flip and not stopped:
            hypotheses += self._flips(hypotheses, fit)
        timing["pose"] = (time.perf_counter() - t0) * 1e3 - timing["network"]
        t2 = time.perf_counter()
        if len(hypotheses) == 1 and not scored:
            best = 0
            hypotheses[0].score = hypotheses[0].token_confidence * hypotheses[0].inlier_ratio
        else:
            score_new()
            best = int(np.argmax([h.score for h in hypotheses]))
        timing["select"] = (time.perf_counter() - t2) * 1e3
        timing["total"] = (time.perf_counter() - t0) * 1e3
        h = hypotheses[best]
        # confidence: how well the pose explains the query, geometrically (the fused reference
        # cloud rendered through it: silhouette IoU x depth agreement, in [0, 1])
        confidence = (h.score if selector == "fused"
                      else float(fused_scores([h], query, posed, cloud=cloud_obj,
                                              config=c.selection, diameter=diameter)[0]))
        # margin: how clearly it beats the best different answer
        margin = selection_margin(hypotheses, best, cloud_obj, diameter, c.selection)
        return PoseEstimate(
            T_cam_obj=h.T_cam_obj, reference_index=h.reference_index,
            confidence=float(np.clip(confidence, 0.0, 1.0)), margin=margin,
            inlier_ratio=h.inlier_ratio, roc_map=h.roc_map, timing_ms=timing,
            hypotheses=hypotheses, skipped=skipped)
