"""``coordar train tokenizer|estimator``: train the ROC tokenizer, then the estimator.

Examples::

    coordar train tokenizer --data data/train --out runs/tok --minutes 30
    coordar train estimator --data data/train --tokenizer runs/tok/model --out runs/est \\
        --minutes 120
    coordar train estimator ... --resume             # continue runs/est/state.*
    coordar train estimator ... --init coordar/checkpoints/coordar_small   # fine-tune
    torchrun --nproc_per_node 2 -m coordar_cli.main train estimator ...       # data parallel

Every flag maps onto a field of :mod:`coordar.train.config` (same name, same default). The run
folder gets ``model.safetensors``/``model.json`` (fp16, usable at any time), ``state.*`` (for
``--resume``), ``log.jsonl``, ``loss.png`` and ``config.json``.
"""

from __future__ import annotations

import argparse
import os
import sys
from dataclasses import fields, replace

from coordar.train.config import (
    AugmentConfig, EstimatorTrainConfig, LoopConfig, TokenizerTrainConfig,
)

_LOOP_HELP = {
    "minutes": "wall-clock budget of this run in minutes; stops cleanly with a checkpoint",
    "plan_minutes": "training minutes planned over all resumed runs; the cosine decays over "
                    "them (0: past runs + --minutes)",
    "max_steps": "stop after this many steps in total (0: budget only)",
    "batch_size": "pairs per step per process",
    "lr": "peak learning rate (AdamW)",
    "min_lr_frac": "cosine floor as a fraction of --lr",
    "warmup_steps": "linear warm-up steps",
    "weight_decay": "AdamW weight decay",
    "grad_clip": "gradient norm clip (0: off)",
    "checkpoint_minutes": "minutes between checkpoints",
    "snapshot_minutes": "keep RUN/snapshots/stepN.* every this many training minutes, over all "
                        "resumed runs (0: none)",
    "log_every": "steps between log lines",
    "threads": "torch.set_num_threads per process",
    "prefetch": "batches prepared ahead on a background thread (0: none)",
    "bf16": "bfloat16 autocast (--no-bf16: fp32); default: bf16 where the CPU or GPU has it "
            "natively, fp32 elsewhere",
    "seed": "random seed",
    "device": "auto, cpu, cuda or cuda:N",
}


def _add_dataclass_flags(parser: argparse.ArgumentParser, instance, helps: dict) -> None:
    for f in fields(instance):
        default = getattr(instance, f.name)
        flag = "--" + f.name.replace("_", "-")
        kind = type(default)
        if kind is bool or f.name == "bf16":  # bf16: None = decide by the hardware
            parser.add_argument(flag, dest=f.name, action=argparse.BooleanOptionalAction,
                                default=default, help=helps.get(f.name, ""))
        else:
            parser.add_argument(flag, dest=f.name, type=kind, default=default,
                                help=f"{helps.get(f.name, '')} (default {default})")


def _loop_from(args, base: LoopConfig) -> LoopConfig:
    return replace(base, **{f.name: getattr(args, f.name) for f in fields(base)})


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="what", required=True)
    tok = sub.add_parser("tokenizer", help="train the VQ-VAE ROC tokenizer")
    est = sub.add_parser("estimator", help="train the CoordAR estimator (tokenizer frozen)")
    tok.add_argument("--init", default="",
                     help="start from this tokenizer checkpoint's weights, e.g. RUN/model or a "
                          "shipped CoordAR checkpoint (fine-tuning)")
    tok.add_argument("--decoder-only", action="store_true",
                     help="with --init: train the decoder alone (encoder and codebook frozen), so "
                          "token ids, and an estimator trained on them, stay valid")
    for p, cfg in ((tok, TokenizerTrainConfig()), (est, EstimatorTrainConfig())):
        p.add_argument("--data", required=True, nargs="+",
                       help="pair dataset folder(s) (coordar generate) or .npz files of stacked "
                            "pairs; several are concatenated")
        p.add_argument("--out", required=True, help="run folder")
        p.add_argument("--resume", action="store_true", help="continue from OUT/state.*")
        p.add_argument("--model", default=cfg.model, choices=["tiny", "small"],
                       help=f"size preset (default {cfg.model})")
        p.add_argument("--augment", default="default", choices=["default", "none"],
                       help="augmentation preset (default: coordar.train.config.AugmentConfig)")
        p.add_argument("--val-count", type=int, default=256,
                       help="held-out pairs for validation at each checkpoint (<= a tenth)")
        _add_dataclass_flags(p, cfg.loop, _LOOP_HELP)
    d = EstimatorTrainConfig()
    est.add_argument("--tokenizer", default="",
                     help="trained tokenizer checkpoint, e.g. RUN/model (optional with --init: "
                          "replaces the initial checkpoint's tokenizer)")
    est.add_argument("--init", default="",
                     help="start from this estimator checkpoint's weights (fine-tuning)")
    est.add_argument("--query-geometry", action=argparse.BooleanOptionalAction,
                     default=d.query_geometry,
                     help="feed the query's own normalised XYZ (off: the paper's RGB-only query); "
                          "default: on, or as the --init checkpoint has it (with --init, "
                          "--no-query-geometry drops its geometry encoder)")
    est.add_argument("--head", default=None, choices=["tokens", "regression"],
                     help="masked-AR tokens, or continuous regression (ablation); default: the "
                          "--init checkpoint's head, else tokens. With --init of the other "
                          "head: its encoders and fusion, a fresh decoder")
    est.add_argument("--mask-ratio-min", type=float, default=d.mask_ratio_min,
                     help=f"lowest per-batch mask ratio (default {d.mask_ratio_min})")
    est.add_argument("--full-mask-prob", type=float, default=d.full_mask_prob,
                     help="share of batches with every token masked, as one-step generation "
                          f"sees them (default {d.full_mask_prob:g})")
    est.add_argument("--rot-max-deg", type=float, default=d.rot_max_deg,
                     help="train on the pairs whose reference-to-query rotation is at most this "
                          f"many degrees (default {d.rot_max_deg:g}: all); widen it gradually")
    est.add_argument("--fusion-depth", type=int, default=d.fusion_depth,
                     help="fusion blocks: with --init, deepen its fusion to this many, the added "
                          "ones starting as identities; from scratch, the model preset's depth "
                          "in its place (default: as the checkpoint or preset has it)")
    est.add_argument("--attention-loss", type=float, default=d.attention_loss,
                     help="weight of the loss that teaches the fusion's cross-attention the "
                          "reference patch each query patch shows (default "
                          f"{d.attention_loss:g}: off)")
    est.add_argument("--rgb-pretrained", default=d.rgb_pretrained,
                     help="LOCAL safetensors of ViT weights for the RGB encoder (never downloaded)")
    est.add_argument("--roll-prob", type=float, default=AugmentConfig().p_roll,
                     help="share of queries rolled by 1-3 quarter turns about the viewing "
                          "direction, exactly (with either --augment preset; default "
                          f"{AugmentConfig().p_roll:g})")


def run(args: argparse.Namespace) -> int:
    from coordar.train.data import load_pair_arrays

    augment = AugmentConfig() if args.augment == "default" else AugmentConfig.none()
    if args.what == "estimator":
        if not 0.0 <= args.roll_prob <= 1.0:
            print(f"error: --roll-prob: expected a share in [0, 1], got {args.roll_prob}",
                  file=sys.stderr)
            return 2
        augment = replace(augment, p_roll=args.roll_prob)
    arrays = load_pair_arrays(args.data if len(args.data) > 1 else args.data[0])
    if args.what == "tokenizer":
        from coordar.train.tokenizer import train_tokenizer

        base = TokenizerTrainConfig()
        cfg = replace(base, loop=_loop_from(args, base.loop), augment=augment, model=args.model,
                      decoder_only=args.decoder_only)
        metrics = train_tokenizer(arrays, args.out, cfg, resume=args.resume,
                                  val_count=args.val_count, init=args.init or None)
    else:
        from coordar.train.estimator import train_estimator

        base = EstimatorTrainConfig()
        cfg = replace(base, loop=_loop_from(args, base.loop), augment=augment, model=args.model,
                      query_geometry=args.query_geometry, head=args.head,
                      mask_ratio_min=args.mask_ratio_min, full_mask_prob=args.full_mask_prob,
                      rgb_pretrained=args.rgb_pretrained, fusion_depth=args.fusion_depth,
                      rot_max_deg=args.rot_max_deg, attention_loss=args.attention_loss)
        metrics = train_estimator(arrays, args.out, args.tokenizer or None, cfg, resume=args.resume,
                                  init=args.init or None, val_count=args.val_count)
    if int(os.environ.get("RANK", "0")) == 0:
        print("final: " + ", ".join(f"{k}={v:.4g}" for k, v in metrics.items()
                                    if isinstance(v, (int, float))))
        print(f"checkpoint: {args.out}/model.safetensors (+ model.json)")
    return 0
