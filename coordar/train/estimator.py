"""Training the CoordAR estimator (``coordar train estimator``), tokenizer frozen.

Per step: a random batch of pairs, augmented (:mod:`coordar.train.augment`); the target query ROC
map is tokenized by the frozen tokenizer; one mask ratio for the batch, a random order per
sample; cross-entropy on the masked tokens (``head="tokens"``). The regression ablation
(``head="regression"``) trains L1 on the coordinates inside the query mask + BCE on the mask.
With ``attention_loss`` the fusion's cross-attention is also taught, per query token, the
reference token showing the same surface (:func:`correspondence_targets`, :func:`attention_loss`).

Held-out pairs are evaluated at every checkpoint with 1-step argmax generation: ROC error (mm,
fraction of d), token accuracy, and a pose proxy (``add_proxy``: the fraction of pairs whose
pose from a trimmed Kabsch fit of predicted ROC to query depth has ADD < 0.1 d, ADD measured on
the query's own points; no RANSAC, so the real estimator does at least as well).
"""

from __future__ import annotations

import json
import threading
from dataclasses import replace
from pathlib import Path

import numpy as np
import torch
import torch.nn as nn
import torch.nn.functional as F

from coordar.errors import CheckpointError, InputError
from coordar.nn.inputs import xyz_map
from coordar.nn.mar import MaskedARDecoder
from coordar.nn.model import HEADS, MODEL_KIND, PRESETS, CoordARConfig, CoordARNet
from coordar.nn.tokenizer import load_tokenizer
from coordar.train.augment import prepare_batch
from coordar.train.config import AugmentConfig, EstimatorTrainConfig, config_to_dict
from coordar.train.data import PairTensors, split_indices, within_rotation
from coordar.train.loop import (
    Prefetcher, Trainer, batch_generator, locked_hooks, start_process,
)


def regression_loss(out: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """L1 on coordinates inside the true mask + 0.1 x BCE on the mask, (B, 4, R, R) each."""
    valid = target[:, 3:]  # (B, 1, R, R)
    l1 = ((out[:, :3] - target[:, :3]).abs() * valid).sum() / (3 * valid.sum()).clamp(min=1)
    return l1 + 0.1 * F.binary_cross_entropy_with_logits(out[:, 3:], valid)


def token_means(roc4: torch.Tensor, patch: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Per token of a ROC map: the mean coordinates of its object pixels and its object share.

    Args:
        roc4: (B, 4, R, R) coordinates + mask (channel 3). patch: token size in pixels.
    Returns:
        ``(mean, cover)``: (B, T, 3) and (B, T), ``T = (R / patch)^2`` tokens in row-major
        order, as the token grid; ``mean`` is 0 where ``cover`` is 0.
    """
    valid = roc4[:, 3:4].float()  # (B, 1, R, R)
    cover = F.avg_pool2d(valid, patch)  # (B, 1, g, g)
    mean = F.avg_pool2d(roc4[:, :3].float() * valid, patch) / cover.clamp(min=1e-6)
    return mean.flatten(2).transpose(1, 2), cover.flatten(1)  # (B, T, 3), (B, T)


def correspondence_targets(ref_roc: torch.Tensor, target: torch.Tensor, patch: int,
                           tol: float = 0.08, min_cover: float = 0.3
                           ) -> tuple[torch.Tensor, torch.Tensor]:
    """For each query token, the reference token that shows the same surface.

    Both maps are in the reference's normalised frame ``S`` (units of the reference's diameter
    estimate): the reference's own ROC map and the query's true one, so a query token and a
    reference token show the same surface where their mean coordinates agree.

    Args:
        ref_roc: (B, 4, R, R) reference ROC + mask. target: (B, 4, R, R) the query's true ROC +
            mask. patch: token size in pixels. tol: the largest distance between the two
            tokens' mean coordinates (units of S). min_cover: the least object share of a
            token, for both tokens.
    Returns:
        ``(index, used)``: (B, T) int64, the reference token whose mean coordinates are
        nearest each query token's; (B, T) bool, where that match counts (both tokens covered,
        nearer than ``tol``: surface the reference saw).
    """
    ref_mean, ref_cover = token_means(ref_roc, patch)  # (B, T, 3), (B, T)
    qry_mean, qry_cover = token_means(target, patch)
    dist = torch.cdist(qry_mean, ref_mean)  # (B, Tq, Tr)
    dist = dist.masked_fill(ref_cover[:, None, :] < min_cover, float("inf"))
    nearest, index = dist.min(dim=-1)  # (B, Tq)
    return index, (qry_cover >= min_cover) & (nearest < tol)


def attention_loss(probs: list[torch.Tensor], index: torch.Tensor, used: torch.Tensor
                   ) -> tuple[torch.Tensor, torch.Tensor]:
    """Negative log of the attention mass on the corresponding reference token, averaged over
    the ``used`` query tokens and the blocks; returns ``(loss, accuracy)``, the accuracy the
    share of those tokens whose most-attended reference token is the corresponding one.

    Args:
        probs: per block, (B, nh, Tq, Tr) attention weights (:meth:`Attention.probabilities`);
            the heads' mean is scored, so heads may split the mass between them.
        index, used: (B, Tq) from :func:`correspondence_targets`.
    """
    if not bool(used.any()):
        zero = probs[0].sum() * 0.0
        return zero, zero.detach()
    losses, hits = [], []
    for p in probs:
        mean = p.float().mean(dim=1)  # (B, Tq, Tr)
        on_true = mean.gather(2, index[..., None])[..., 0]  # (B, Tq)
        losses.append(-on_true.clamp(min=1e-8).log()[used].mean())
        hits.append((mean.argmax(-1) == index)[used].float().mean())
    return torch.stack(losses).mean(), torch.stack(hits).mean().detach()


def kabsch(src: np.ndarray, dst: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Least-squares rotation R and translation t with ``dst ~ R src + t``; (N, 3) each."""
    cs, cd = src.mean(0), dst.mean(0)
    H = (src - cs).T @ (dst - cd)
    U, _, Vt = np.linalg.svd(H)
    D = np.diag([1.0, 1.0, np.sign(np.linalg.det(Vt.T @ U.T))])
    R = Vt.T @ D @ U.T
    return R, cd - R @ cs


def pose_proxy_success(pred_ref_m: np.ndarray, qry_m: np.ndarray, T_ref_query: np.ndarray,
                       diameter: float) -> bool:
    """Trimmed Kabsch (3 passes keeping the best 60%) of query points onto predicted reference
    points; success when ADD over the query points < 0.1 ``diameter``."""
    if len(qry_m) < 6:
        return False
    keep = np.ones(len(qry_m), dtype=bool)
    for _ in range(3):
        R, t = kabsch(qry_m[keep], pred_ref_m[keep])
        res = np.linalg.norm(qry_m @ R.T + t - pred_ref_m, axis=1)
        keep = res <= np.quantile(res, 0.6)
    gt = qry_m @ T_ref_query[:3, :3].T + T_ref_query[:3, 3]
    add = np.linalg.norm(qry_m @ R.T + t - gt, axis=1).mean()
    return bool(add < 0.1 * diameter)


@torch.no_grad()
def evaluate_estimator(net: CoordARNet, pairs: PairTensors, indices: torch.Tensor,
                       device: torch.device, batch_size: int = 32, steps: int = 1
                       ) -> dict[str, float]:
    """Held-out metrics with ``steps``-step argmax generation (see the module docstring)."""
    gen = torch.Generator().manual_seed(0)
    sums: dict[str, float] = {}
    n = 0
    for i in range(0, len(indices), batch_size):
        idx = indices[i:i + batch_size]
        raw = pairs.batch(idx, device)
        inputs, target = prepare_batch(raw, AugmentConfig.none(), gen)
        pred = net.predict_from_inputs(inputs, steps=steps, order="raster")
        roc_pred = pred.roc.permute(0, 3, 1, 2)  # (B, 3, R, R)
        valid = target[:, 3] > 0.5  # (B, R, R)
        both = valid & pred.mask
        d = inputs.ref_frames.diameter  # (B,)
        err = (roc_pred - target[:, :3]).norm(dim=1)  # (B, R, R)
        batch = {"roc_error_frac_d": float((err * both).sum() / both.sum().clamp(min=1)),
                 "roc_error_mm": float((err * d.view(-1, 1, 1) * 1000 * both).sum()
                                       / both.sum().clamp(min=1)),
                 "mask_iou": float(both.sum() / (valid | pred.mask).sum().clamp(min=1))}
        if net.config.head == "tokens":
            ids = net.tokenizer.tokenize(target)  # (B, T)
            batch["token_acc"] = float((pred.token_ids.view(len(idx), -1) == ids).float().mean())
            batch["token_conf"] = float(pred.token_confidence.mean())
        # pose proxy: predicted ROC -> reference-camera metres vs query camera points
        pts_ref = inputs.ref_frames.from_roc(pred.roc).cpu().numpy()  # (B, R, R, 3)
        qry_xyz = xyz_map(raw["qry_depth"], raw["qry_K"]).cpu().numpy()  # (B, R, R, 3)
        use = (both & (raw["qry_depth"] > 0)).cpu().numpy()
        T = raw["T_ref_query"].cpu().numpy().astype(np.float64)
        ok = [pose_proxy_success(pts_ref[b][use[b]].astype(np.float64),
                                 qry_xyz[b][use[b]].astype(np.float64), T[b], float(d[b]))
              for b in range(len(idx))]
        batch["add_proxy"] = float(np.mean(ok))
        for k, v in batch.items():
            sums[k] = sums.get(k, 0.0) + v * len(idx)
        n += len(idx)
    return {k: v / max(n, 1) for k, v in sums.items()}


def build_estimator(cfg: EstimatorTrainConfig, tokenizer_path: str | None, init: str | None,
                    resolution: int) -> CoordARNet:
    """The network to train: from ``init`` (a shipped checkpoint; fine-tuning), or a fresh
    preset around the trained tokenizer at ``tokenizer_path``.

    From ``init``: a given ``tokenizer_path`` replaces its tokenizer (one fine-tuned on new
    data, say); a ``cfg.head`` other than the checkpoint's gets a fresh decoder on the trained
    encoders; a ``cfg.query_geometry`` other than the checkpoint's adds or drops the
    query-geometry encoder; a ``cfg.fusion_depth`` deepens its fusion (from scratch: the
    preset's fusion depth in its place)."""
    if init:
        net = CoordARNet.from_checkpoint(init)
        if tokenizer_path:
            net.set_tokenizer(load_tokenizer(tokenizer_path))
        net = net.with_head(cfg.head or net.config.head, cfg.query_geometry)
        return net.with_fusion_depth(cfg.fusion_depth) if cfg.fusion_depth else net
    if not tokenizer_path:
        raise CheckpointError("tokenizer: a trained tokenizer checkpoint is required "
                              "(or --init a CoordAR checkpoint)")
    tok = load_tokenizer(tokenizer_path)
    if tok.config.resolution != resolution:
        raise CheckpointError(f"{tokenizer_path}: tokenizer resolution {tok.config.resolution} "
                              f"differs from the data's {resolution}")
    mcfg = PRESETS[cfg.model](tokenizer=tok.config,
                              query_geometry=cfg.query_geometry is not False,
                              head=cfg.head or HEADS[0])
    net = CoordARNet(replace(mcfg, fusion_depth=cfg.fusion_depth or mcfg.fusion_depth))
    net.set_tokenizer(tok)
    if cfg.rgb_pretrained:
        net.rgb_encoder.load_local_weights(cfg.rgb_pretrained)
    return net


def train_estimator(arrays: dict, run_dir: str | Path, tokenizer_path: str | None,
                    cfg: EstimatorTrainConfig = EstimatorTrainConfig(), resume: bool = False,
                    init: str | None = None, val_count: int = 256,
                    model_config: CoordARConfig | None = None) -> dict:
    """Train (or resume, or fine-tune) the estimator; returns the last logged metrics.

    Args:
        arrays: stacked pairs (:func:`coordar.train.data.load_pair_arrays`).
        run_dir: output folder. tokenizer_path: trained tokenizer checkpoint.
        cfg: training configuration. resume: continue ``run_dir/state.*`` (the model config is
            read from it). init: start from this CoordAR checkpoint's weights.
        val_count: held-out pairs (at most a tenth of the data), drawn from the pairs the run
            started with (``split_pairs`` in ``config.json``): a resume may append sources to
            ``arrays`` (after the first ones, in order) and their pairs are all trained on.
        model_config: build exactly this model instead (its tokenizer is still loaded from
            ``tokenizer_path``).
    """
    loop = cfg.loop
    run_dir = Path(run_dir)
    device, dist_info = start_process(loop)
    R = int(arrays["ref_rgb"].shape[1])
    saved = (json.loads((run_dir / "config.json").read_text())
             if resume and (run_dir / "config.json").exists() else None)
    if saved is not None:
        net = CoordARNet(CoordARConfig.from_dict(saved["model"]))
    elif model_config is not None:
        net = CoordARNet(model_config)
        if tokenizer_path:
            net.set_tokenizer(load_tokenizer(tokenizer_path))
    else:
        net = build_estimator(cfg, tokenizer_path, init, R)
    net = net.to(device)
    head = net.config.head
    pairs = PairTensors(arrays)
    # the held-out pairs are drawn from the sources the run started with, so sources appended
    # on a resume add training pairs only
    split_pairs = int(saved.get("split_pairs", len(pairs))) if saved else len(pairs)
    train_idx, val_idx = split_indices(len(pairs), val_count, seed=loop.seed, pool=split_pairs)
    train_idx = within_rotation(pairs, train_idx, cfg.rot_max_deg)
    val_idx = (within_rotation(pairs, val_idx, cfg.rot_max_deg)
               if len(val_idx) else val_idx)
    gen, gen_hooks = batch_generator(loop, dist_info)
    gen_lock = threading.Lock()
    gen_hooks = locked_hooks(gen_hooks, gen_lock)

    def make_batch():
        """Every random draw of a step: pairs, augmentation, target tokens, token mask."""
        pick = train_idx[torch.randint(0, len(train_idx), (loop.batch_size,), generator=gen)]
        inputs, target = prepare_batch(pairs.batch(pick, device), cfg.augment, gen)
        if head == "regression":
            return inputs, target, None, None
        with torch.no_grad():
            ids = net.tokenizer.tokenize(target)  # (B, T) frozen tokenizer
        masked = net.decoder.sample_mask(len(pick), gen, cfg.mask_ratio_min, cfg.mask_ratio_std,
                                         device, cfg.full_mask_prob)  # (B, T)
        return inputs, target, ids, masked

    batches: list[Prefetcher] = []  # started at the first step, after a resume set the generator
    # the cross-attention's inputs of every fusion block in a training forward, for the
    # correspondence loss (evaluation runs in eval mode and records nothing)
    attended: list[tuple] = []
    if cfg.attention_loss > 0:
        for blk in net.fusion.blocks:
            blk.cross_attn.register_forward_hook(
                lambda m, args, out: attended.append((m, args[0], args[1])) if m.training
                else None)
    patch = net.config.tokenizer.downsample

    def step_fn(module: nn.Module, step: int):
        if not batches:
            batches.append(Prefetcher(make_batch, loop.prefetch, gen_lock))
        inputs, target, ids, masked = batches[0].next()
        args = (inputs.ref_rgb, inputs.ref_roc, inputs.qry_rgb, inputs.qry_geo)
        attended.clear()
        if head == "regression":
            loss, info = regression_loss(module(*args), target), {}
        else:
            logits = module(*args, ids, masked)  # (B, T, K)
            loss, acc = MaskedARDecoder.loss(logits, ids, masked)
            info = {"token_acc": acc.item(), "mask_ratio": masked.float().mean().item()}
        if cfg.attention_loss > 0:
            index, used = correspondence_targets(inputs.ref_roc, target, patch)
            a_loss, a_acc = attention_loss([m.probabilities(q, k) for m, q, k in attended],
                                           index, used)
            loss = loss + cfg.attention_loss * a_loss
            info.update(attn_loss=a_loss.item(), attn_acc=a_acc.item())
        return loss, info

    run_config = {"train": config_to_dict(cfg), "model": net.config.to_dict(),
                  "tokenizer_checkpoint": str(tokenizer_path or ""), "init": str(init or ""),
                  "split_pairs": split_pairs}
    evaluate = ((lambda: evaluate_estimator(net, pairs, val_idx, device))
                if len(val_idx) else None)
    trainer = Trainer(net, step_fn, loop, run_dir, kind=MODEL_KIND, export=net.checkpoint,
                      device=device, dist_info=dist_info, extra_state=gen_hooks,
                      run_config=run_config, evaluate=evaluate)
    trainer.prepare(resume)
    if dist_info.is_main:
        print(f"estimator: {net.trainable_parameters() / 1e6:.2f} M trainable parameters, "
              f"{len(train_idx)} training pairs, {len(val_idx)} held out, device {device}, "
              f"{dist_info.world_size} process(es)", flush=True)
    try:
        return trainer.fit()
    finally:
        for b in batches:
            b.close()
