"""Training the ROC tokenizer (``coordar train tokenizer``).

The tokenizer autoencodes ground-truth query ROC maps ``X_Q`` (query points in the reference
frame, built on the fly from augmented crops), the maps the estimator will have to generate.
Logged per step: loss, L1, mask BCE, codebook perplexity and usage, reconstruction error in mm
and as a fraction of the diameter; on held-out pairs at each checkpoint the same errors.
"""

from __future__ import annotations

import json
import sys
from dataclasses import replace
from pathlib import Path

import torch
import torch.nn as nn

from coordar.errors import CheckpointError
from coordar.nn.tokenizer import (
    TOKENIZER_KIND, TokenizerConfig, VQTokenizer, reconstruction_error, tokenizer_checkpoint,
)
from coordar.train.augment import prepare_batch
from coordar.train.config import AugmentConfig, TokenizerTrainConfig, config_to_dict
from coordar.train.data import PairTensors, split_indices
from coordar.train.loop import Trainer, batch_generator, start_process

TOKENIZER_PRESETS = {"tiny": TokenizerConfig.tiny, "small": TokenizerConfig.small}


class _TokenizerStep(nn.Module):
    """What DDP wraps: ROC maps in, loss and reconstruction out.

    With ``decoder_only`` the encoder and quantiser stay frozen and in eval mode (no EMA codebook
    updates, no dead-code restarts), so token ids never change.
    """

    def __init__(self, tok: VQTokenizer, decoder_only: bool = False):
        super().__init__()
        self.tok = tok
        self.decoder_only = decoder_only
        if decoder_only:
            for p in list(tok.encoder.parameters()) + list(tok.quantizer.parameters()):
                p.requires_grad_(False)

    def train(self, mode: bool = True) -> "_TokenizerStep":
        super().train(mode)
        if self.decoder_only:
            self.tok.encoder.eval()
            self.tok.quantizer.eval()
        return self

    def forward(self, roc4: torch.Tensor):
        out = self.tok(roc4)
        loss, stats = self.tok.loss(roc4, out)
        return loss, out, stats


@torch.no_grad()
def evaluate_tokenizer(tok: VQTokenizer, pairs: PairTensors, indices: torch.Tensor,
                       device: torch.device, batch_size: int = 64) -> dict[str, float]:
    """Mean reconstruction error (mm, fraction of d), mask IoU and perplexity on ``indices``
    (no augmentation)."""
    tok.eval()
    totals: dict[str, float] = {}
    n = 0
    gen = torch.Generator().manual_seed(0)
    for i in range(0, len(indices), batch_size):
        idx = indices[i:i + batch_size]
        inputs, target = prepare_batch(pairs.batch(idx, device), AugmentConfig.none(), gen)
        out = tok(target)
        errs = reconstruction_error(out.roc, out.mask_logit, target, inputs.ref_frames.diameter)
        errs["perplexity"] = out.perplexity
        for k, v in errs.items():
            totals[k] = totals.get(k, 0.0) + v * len(idx)
        n += len(idx)
    return {k: v / max(n, 1) for k, v in totals.items()}


def initial_tokenizer(path: str | Path) -> VQTokenizer:
    """The trained tokenizer in ``path``: a tokenizer checkpoint, or the one inside a CoordAR
    estimator checkpoint (so a fresh machine can fine-tune from the shipped model alone)."""
    from coordar.checkpoint import load_checkpoint_config
    from coordar.nn.model import MODEL_KIND, CoordARNet
    from coordar.nn.tokenizer import load_tokenizer

    if load_checkpoint_config(path)["kind"] == MODEL_KIND:
        return CoordARNet.from_checkpoint(path).tokenizer
    return load_tokenizer(path)


def train_tokenizer(arrays: dict, run_dir: str | Path, cfg: TokenizerTrainConfig = TokenizerTrainConfig(),
                    resume: bool = False, model_config: TokenizerConfig | None = None,
                    val_count: int = 256, init: str | Path | None = None) -> dict:
    """Train (or resume) a tokenizer on stacked pair ``arrays``; returns the last metrics.

    Args:
        arrays: from :func:`coordar.train.data.load_pair_arrays`.
        run_dir: output folder (state, shipping checkpoint ``model.*``, log, loss.png).
        cfg: training configuration. resume: continue from ``run_dir/state.*``.
        model_config: overrides the preset named by ``cfg.model``.
        val_count: held-out pairs for validation (at most a tenth of the data).
        init: start from this trained tokenizer (see :func:`initial_tokenizer`); its config
            replaces the preset. Required with ``cfg.decoder_only``.
    """
    loop = cfg.loop
    run_dir = Path(run_dir)
    if cfg.decoder_only and not init and not resume:
        raise CheckpointError("decoder_only: fine-tuning the decoder alone needs an initial "
                              "tokenizer (--init)")
    device, dist_info = start_process(loop)
    start = initial_tokenizer(init) if init and not resume else None
    saved = run_dir / "config.json"
    if resume and saved.exists():  # the run's own architecture (it may have come from --init)
        mcfg = TokenizerConfig.from_dict(json.loads(saved.read_text())["tokenizer"])
    elif start is not None:
        mcfg = start.config
    else:
        mcfg = model_config or TOKENIZER_PRESETS[cfg.model]()
    if mcfg.resolution != int(arrays["ref_rgb"].shape[1]):
        if start is not None:
            raise CheckpointError(f"{init}: tokenizer resolution {mcfg.resolution} differs from "
                                  f"the data's {int(arrays['ref_rgb'].shape[1])}")
        mcfg = replace(mcfg, resolution=int(arrays["ref_rgb"].shape[1]))
    tok = VQTokenizer(mcfg).to(device)
    if start is not None:
        tok.load_state_dict(start.state_dict())
        tok.train()
    pairs = PairTensors(arrays)
    train_idx, val_idx = split_indices(len(pairs), val_count, seed=loop.seed)
    gen, gen_hooks = batch_generator(loop, dist_info)

    def step_fn(module: nn.Module, step: int):
        pick = train_idx[torch.randint(0, len(train_idx), (loop.batch_size,), generator=gen)]
        inputs, target = prepare_batch(pairs.batch(pick, device), cfg.augment, gen)
        loss, out, stats = module(target)
        errs = reconstruction_error(out.roc.detach(), out.mask_logit.detach(), target,
                                    inputs.ref_frames.diameter)
        return loss, {**stats, "perplexity": out.perplexity, "usage": out.usage,
                      "error_mm": errs["error_mm"], "error_frac_d": errs["error_frac_d"]}

    def export():
        return tokenizer_checkpoint(tok)

    evaluate = (lambda: evaluate_tokenizer(tok, pairs, val_idx, device)) if len(val_idx) else None
    trainer = Trainer(_TokenizerStep(tok, cfg.decoder_only), step_fn, loop, run_dir,
                      kind=TOKENIZER_KIND, export=export, device=device, dist_info=dist_info, extra_state=gen_hooks,
                      run_config={"train": config_to_dict(cfg), "tokenizer": mcfg.to_dict(),
                                  "init": str(init or "")},
                      evaluate=evaluate)
    trainer.prepare(resume)
    metrics = trainer.fit()
    if cfg.decoder_only and dist_info.is_main:
        _write_estimator(run_dir, tok, init or json.loads(saved.read_text()).get("init", ""))
    return metrics


def _write_estimator(run_dir: Path, tok: VQTokenizer, init: str | Path) -> None:
    """After a decoder-only run from a CoordAR checkpoint: that estimator with the fine-tuned
    tokenizer, ``run_dir/estimator.*``, ready to use (its token ids are unchanged)."""
    from coordar.checkpoint import load_checkpoint_config
    from coordar.nn.model import MODEL_KIND, CoordARNet

    if not init or load_checkpoint_config(init)["kind"] != MODEL_KIND:
        return
    net = CoordARNet.from_checkpoint(init)
    net.set_tokenizer(tok.cpu())
    tok_meta = load_checkpoint_config(run_dir / "model").get("meta", {})
    net.save(run_dir / "estimator", meta={
        **load_checkpoint_config(init).get("meta", {}),
        "decoder_fine_tune": {"from": str(init), "tokenizer": str(run_dir / "model"),
                              **{k: tok_meta.get(k) for k in ("step", "elapsed_s", "last")}}})
    print(f"estimator with this tokenizer: {run_dir / 'estimator'}.safetensors (+ .json)",
          file=sys.stderr)
