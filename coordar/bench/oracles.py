"""What only the benchmark may know: ground-truth stand-ins for the network and the oracle
selector (evaluation only; the estimator's API never takes ground truth).

- :class:`GroundTruthRocNet` plugs into :class:`~coordar.estimator.PoseEstimator` in place of
  ``CoordARNet`` and returns the true query ROC map (the ``gt-roc`` ceiling); with a tokenizer,
  the true ROC map is tokenized and decoded first (``tokenizer-oracle``): what a perfect token
  predictor could reach through the VQ bottleneck. The ceilings so run through exactly the same
  crops, pose solver and selector as the real method. They need the query's ground-truth pose,
  set per query with :meth:`GroundTruthRocNet.set_ground_truth` (the references carry theirs).
- :func:`oracle_select` chooses, among the hypotheses an estimate returned
  (``PoseEstimate.hypotheses``), the one closest to the ground truth (smallest ADD): the bench's
  ``oracle`` rows, the ceiling of any selector on those hypotheses.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from coordar.errors import InputError
from coordar.geometry.roc import estimate_roc_frame, query_roc_map
from coordar.geometry.transforms import invert, transform_points
from coordar.nn.model import RocPrediction
from coordar.types import Hypothesis


@dataclass(frozen=True)
class _Config:
    resolution: int


class GroundTruthRocNet:
    """Returns the ground-truth ROC map (optionally through a VQ tokenizer round trip)."""

    def __init__(self, resolution: int = 128, tokenizer=None):
        self.config = _Config(resolution)
        self.tokenizer = tokenizer
        self._T_query_obj: np.ndarray | None = None

    def eval(self) -> "GroundTruthRocNet":
        return self

    def set_ground_truth(self, T_query_obj: np.ndarray) -> None:
        """The query's ground-truth ``T_cam_obj`` (4x4), for every call until set again."""
        self._T_query_obj = np.asarray(T_query_obj, dtype=np.float64)

    def encode_references(self, references: list) -> list:
        """The references themselves: the ground truth needs nothing else of them."""
        return list(references)

    def predict_views(self, references: list, queries: list, **_) -> RocPrediction:
        """As :meth:`coordar.nn.model.CoordARNet.predict_views` (one query per reference, or
        one for all); each reference (crop) carries its ``T_cam_obj``."""
        if self._T_query_obj is None:
            raise RuntimeError("GroundTruthRocNet: call set_ground_truth with the query's pose")
        if any(getattr(ref, "T_cam_obj", None) is None for ref in references):
            raise InputError("references: GroundTruthRocNet needs each reference's T_cam_obj")
        queries = list(queries) * len(references) if len(queries) == 1 else queries
        rocs, masks, centers, diameters = [], [], [], []
        for ref, qry in zip(references, queries):
            frame = estimate_roc_frame(ref.depth, ref.mask, ref.K)
            T_ref_query = np.asarray(ref.T_cam_obj, np.float64) @ invert(self._T_query_obj)
            roc, valid = query_roc_map(qry.depth, qry.mask, qry.K, T_ref_query, frame)
            rocs.append(roc)
            masks.append(valid)
            centers.append(frame.center)
            diameters.append(frame.diameter)
        roc = np.stack(rocs).astype(np.float32)  # (B, R, R, 3)
        mask = np.stack(masks)  # (B, R, R)
        B, R = roc.shape[:2]
        ids = np.full((B, 1, 1), -1, np.int64)
        if self.tokenizer is not None:
            roc, mask, ids = self._round_trip(roc, mask)
        mask_prob = mask.astype(np.float32)
        return RocPrediction(
            roc=roc * mask[..., None], mask=mask, mask_prob=mask_prob,
            pixel_confidence=mask_prob.copy(), token_ids=ids,
            token_confidence=np.ones(ids.shape, np.float32),
            ref_center=np.stack(centers), ref_diameter=np.asarray(diameters))

    def _round_trip(self, roc: np.ndarray, mask: np.ndarray):
        import torch

        dev = next(self.tokenizer.parameters()).device
        roc4 = torch.from_numpy(np.concatenate([roc, mask[..., None].astype(np.float32)], -1))
        roc4 = roc4.permute(0, 3, 1, 2).contiguous().to(dev)  # (B, 4, R, R)
        with torch.no_grad():
            ids = self.tokenizer.tokenize(roc4)  # (B, T)
            roc_dec, mask_logit = self.tokenizer.decode_ids(ids)  # (B,3,R,R), (B,1,R,R)
        g = self.tokenizer.config.grid
        mask_dec = (mask_logit[:, 0] > 0).cpu().numpy()
        roc_dec = roc_dec.permute(0, 2, 3, 1).float().cpu().numpy()
        return roc_dec, mask_dec, ids.view(-1, g, g).cpu().numpy()


def oracle_scores(hypotheses: list[Hypothesis], T_cam_obj_gt: np.ndarray,
                  model_points: np.ndarray) -> np.ndarray:
    """(H,) minus the ADD error (metres) of each hypothesis against the ground truth.

    Args:
        hypotheses: the poses to score. T_cam_obj_gt: 4x4 true pose of the object in the query
            camera. model_points: (M, 3) object-frame model points, metres.
    """
    gt = transform_points(T_cam_obj_gt, model_points)
    return np.array([-np.linalg.norm(transform_points(h.T_cam_obj, model_points) - gt,
                                     axis=1).mean() for h in hypotheses])


def oracle_select(hypotheses: list[Hypothesis], T_cam_obj_gt: np.ndarray,
                  model_points: np.ndarray) -> int:
    """Score every hypothesis in place with :func:`oracle_scores` (``Hypothesis.score``: minus
    the ADD in metres, so no margin can be read from it) and return the index of the best.

    Raises:
        InputError: no hypotheses.
    """
    if not hypotheses:
        raise InputError("hypotheses: empty")
    scores = oracle_scores(hypotheses, T_cam_obj_gt, model_points)
    for h, s in zip(hypotheses, scores):
        h.score = float(s)
    return int(np.argmax(scores))
