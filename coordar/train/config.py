"""Training configurations: one dataclass per component, defaults in one place.

The ``coordar train`` command maps its flags onto these fields (same names, same defaults), and
each run writes the config it used into its run folder (``config.json``).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field, fields



@dataclass(frozen=True)
class AugmentConfig:
    """Training-time augmentation of reference/query crops (all probabilities per sample).

    Backgrounds: with ``p_background_swap`` the background is another pair's raw crop, with
    ``p_background_noise`` random colour noise; otherwise it is cleaned to black by the mask (what
    :func:`coordar.views.crops.zoom_in` does at inference), or left raw when
    ``clean_background`` is False.
    """

    p_crop_jitter: float = 0.8
    crop_scale: float = 0.12  # zoom factor drawn from [1 - s, 1 + s]
    crop_shift: float = 0.06  # shift drawn from +-s x R pixels
    p_colour_jitter: float = 0.8
    brightness: float = 0.3
    contrast: float = 0.3
    saturation: float = 0.3
    p_background_swap: float = 0.2
    p_background_noise: float = 0.1
    clean_background: bool = True
    depth_noise_m: float = 0.001  # per-pixel gaussian sigma, constant part
    depth_noise_rel: float = 0.002  # ... plus this fraction of the depth
    depth_dropout: float = 0.01  # fraction of pixels set invalid
    p_ref_corruption: float = 0.5  # mask out patches of the reference ROC input
    # roll the query camera by 1-3 quarter turns about its viewing direction (exact): the
    # pose turns by up to 180 degrees while the surface seen stays the reference's
    p_roll: float = 0.0
    ref_patches: int = 3
    ref_patch_frac: float = 0.25  # largest patch side as a fraction of R

    @staticmethod
    def none() -> "AugmentConfig":
        """No augmentation at all (tests, evaluation)."""
        return AugmentConfig(p_crop_jitter=0.0, p_colour_jitter=0.0, p_background_swap=0.0,
                             p_background_noise=0.0, depth_noise_m=0.0, depth_noise_rel=0.0,
                             depth_dropout=0.0, p_ref_corruption=0.0)


@dataclass(frozen=True)
class LoopConfig:
    """What every training run shares: budget, optimiser, checkpointing, threads."""

    minutes: float = 60.0  # wall-clock budget of this invocation
    # The whole campaign's training time over every resumed run: the cosine decays over it, so a
    # run of `minutes` that stops early leaves the learning rate where the plan has it. 0: this
    # run's end is the plan's end (past runs' time + `minutes`).
    plan_minutes: float = 0.0
    max_steps: int = 0  # stop after this many steps in total (0 = no limit)
    batch_size: int = 32  # per process
    lr: float = 3e-4
    min_lr_frac: float = 0.1  # cosine floor as a fraction of lr
    warmup_steps: int = 200
    weight_decay: float = 0.05
    grad_clip: float = 1.0
    checkpoint_minutes: float = 5.0
    # Keep a copy of the shipping checkpoint every this many training minutes (over all runs)
    # under run/snapshots/, for a learning curve; 0: none.
    snapshot_minutes: float = 0.0
    log_every: int = 10
    threads: int = 2
    # Batches made this many steps ahead on a background thread (0: on the training thread).
    prefetch: int = 2
    # autocast to bfloat16; None: where it is native (a CUDA device with bf16, a CPU with AMX
    # or AVX-512 BF16; coordar.train.loop.native_bf16), fp32 elsewhere
    bf16: bool | None = None
    seed: int = 0
    device: str = "auto"  # auto = cuda if available else cpu


@dataclass(frozen=True)
class TokenizerTrainConfig:
    loop: LoopConfig = field(default_factory=LoopConfig)
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    model: str = "small"  # TokenizerConfig preset
    # Fine-tune the decoder only: encoder and codebook frozen, so every ROC map keeps its token
    # ids and an estimator trained on those ids stays valid (needs an initial tokenizer).
    decoder_only: bool = False


@dataclass(frozen=True)
class EstimatorTrainConfig:
    loop: LoopConfig = field(default_factory=lambda: LoopConfig(lr=4e-4))
    augment: AugmentConfig = field(default_factory=AugmentConfig)
    model: str = "small"  # CoordARConfig preset
    # the query's own normalised XYZ as a second query modality; None: the init checkpoint's
    # choice when fine-tuning, else on
    query_geometry: bool | None = None
    # "tokens" (masked AR) or "regression" (w/o tokenization ablation); None: the init
    # checkpoint's head when fine-tuning, else "tokens"
    head: str | None = None
    mask_ratio_min: float = 0.7  # per-batch mask ratio ~ truncated normal on [min, 1], mean 1
    mask_ratio_std: float = 0.25
    # the share of batches with every token masked, the one-step sampler's condition, which
    # the ratios above rarely reach (0: none; docs/experiments.md)
    full_mask_prob: float = 0.0
    # Train on the pairs whose reference-to-query rotation is at most this (degrees; 180: all).
    # Fine-tuning the 0-90 degree network on pairs up to 180 degrees undoes its small-rotation
    # skill within a hundred steps (docs/experiments.md): widen the range gradually.
    rot_max_deg: float = 180.0
    # fusion blocks: fine-tuning deepens the init checkpoint's fusion to this many, the added
    # ones starting as identities; from scratch, the preset's depth in its place (0: as is)
    fusion_depth: int = 0
    rgb_pretrained: str = ""  # local safetensors of a ViT for the RGB encoder (never downloaded)
    # weight of the correspondence loss on the fusion's cross-attention (0: off): each query
    # token that shows surface the reference saw is taught to attend to the reference token
    # showing it (coordar.train.estimator.correspondence_targets); left alone, the attention
    # stays near uniform (docs/experiments.md)
    attention_loss: float = 0.0


def config_to_dict(cfg) -> dict:
    return asdict(cfg)


def config_from_dict(cls, d: dict):
    """Rebuild a (nested) config dataclass from :func:`config_to_dict` output."""
    kwargs = {}
    for f in fields(cls):
        if f.name not in d:
            continue
        v = d[f.name]
        sub = {"loop": LoopConfig, "augment": AugmentConfig}.get(f.name)
        kwargs[f.name] = config_from_dict(sub, v) if sub and isinstance(v, dict) else v
    return cls(**kwargs)
