"""ROC tokenizer: a VQ-VAE that turns a ROC map into an 8x8 grid of discrete tokens and back.

Input and output are 4-channel maps (B, 4, R, R): three normalised coordinates (background 0) and
the object mask, so the background is explicit: the decoder outputs the coordinates and a mask
*logit*, and a pixel is object where the logit is positive. The encoder downsamples by 16
(128 px -> 8 x 8 = 64 tokens). The codebook is learned by exponential moving averages (no
gradient) with dead-code restart: a code whose running usage falls below a threshold is moved onto
a random encoder output of the current batch, which keeps the whole codebook in use. Usage and
perplexity are reported every step.

Trained first (``coordar train tokenizer``), then frozen inside the estimator, whose masked
autoregressive decoder predicts these token ids and embeds them from this codebook.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field

import torch
import torch.distributed as dist
import torch.nn as nn
import torch.nn.functional as F


@dataclass(frozen=True)
class TokenizerConfig:
    """Sizes of the VQ-VAE. ``channels`` has one entry per stride-2 stage; 4 stages = /16."""

    resolution: int = 128
    channels: tuple[int, ...] = (32, 64, 128, 192)
    res_blocks: int = 1
    code_dim: int = 32
    codebook_size: int = 1024
    ema_decay: float = 0.99
    commitment: float = 0.25
    dead_code_fraction: float = 0.03  # restart a code used < this x the uniform share per step

    @property
    def downsample(self) -> int:
        return 2 ** len(self.channels)

    @property
    def grid(self) -> int:
        """Tokens per side (8 for 128 px)."""
        return self.resolution // self.downsample

    @property
    def num_tokens(self) -> int:
        return self.grid ** 2

    def to_dict(self) -> dict:
        d = asdict(self)
        d["channels"] = list(self.channels)
        return d

    @staticmethod
    def from_dict(d: dict) -> "TokenizerConfig":
        d = dict(d)
        d["channels"] = tuple(d["channels"])
        return TokenizerConfig(**d)

    @staticmethod
    def tiny() -> "TokenizerConfig":
        """For tests: a few thousand parameters' worth of convolutions."""
        return TokenizerConfig(channels=(8, 16, 16, 32), code_dim=8, codebook_size=64)

    @staticmethod
    def small() -> "TokenizerConfig":
        """The shipped tokenizer (about 2 M parameters)."""
        return TokenizerConfig()


def _norm(c: int) -> nn.GroupNorm:
    return nn.GroupNorm(math.gcd(8, c), c)


class ResBlock(nn.Module):
    def __init__(self, c: int):
        super().__init__()
        self.body = nn.Sequential(_norm(c), nn.SiLU(), nn.Conv2d(c, c, 3, padding=1),
                                  _norm(c), nn.SiLU(), nn.Conv2d(c, c, 3, padding=1))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return x + self.body(x)  # (B, C, H, W)


class EMAQuantizer(nn.Module):
    """Nearest-code quantiser with an EMA-learned codebook and dead-code restart.

    Under ``torch.distributed`` the assignment statistics are summed over processes and
    restarted codes are broadcast from rank 0, so every process keeps the same codebook.
    """

    def __init__(self, size: int, dim: int, decay: float, dead_fraction: float):
        super().__init__()
        self.size, self.dim, self.decay, self.dead_fraction = size, dim, decay, dead_fraction
        self.register_buffer("codebook", torch.randn(size, dim) * 0.1)  # (K, D)
        self.register_buffer("ema_count", torch.ones(size))  # (K,)
        self.register_buffer("ema_sum", self.codebook.clone())  # (K, D)
        self.register_buffer("initialised", torch.zeros((), dtype=torch.bool))

    def nearest(self, z: torch.Tensor) -> torch.Tensor:
        """(N, D) -> (N,) index of the nearest code (squared euclidean)."""
        e = self.codebook  # (K, D)
        dist2 = z.pow(2).sum(1, keepdim=True) - 2 * z @ e.t() + e.pow(2).sum(1)[None]  # (N, K)
        return dist2.argmin(dim=1)

    @torch.no_grad()
    def _update(self, z: torch.Tensor, ids: torch.Tensor) -> None:
        distributed = dist.is_available() and dist.is_initialized()
        share = z.shape[0] / self.size  # uniform assignments per code per step
        if not bool(self.initialised):
            pick = torch.randint(0, z.shape[0], (self.size,), device=z.device)
            self.codebook.copy_(z[pick] + 1e-3 * torch.randn_like(z[pick]))
            if distributed:
                dist.broadcast(self.codebook, 0)
            self.ema_count.fill_(share)
            self.ema_sum.copy_(self.codebook * share)
            self.initialised.fill_(True)
            ids = self.nearest(z)
        onehot = F.one_hot(ids, self.size).to(z.dtype)  # (N, K)
        count = onehot.sum(0)  # (K,)
        total = onehot.t() @ z  # (K, D)
        if distributed:
            dist.all_reduce(count)
            dist.all_reduce(total)
            count = count / dist.get_world_size()
            total = total / dist.get_world_size()
        self.ema_count.mul_(self.decay).add_(count, alpha=1 - self.decay)
        self.ema_sum.mul_(self.decay).add_(total, alpha=1 - self.decay)
        self.codebook.copy_(self.ema_sum / self.ema_count.clamp(min=1e-5)[:, None])
        dead = self.ema_count < self.dead_fraction * share  # (K,) identical on every process
        n_dead = int(dead.sum())
        if n_dead:
            pick = torch.randint(0, z.shape[0], (n_dead,), device=z.device)
            self.codebook[dead] = z[pick]
            if distributed:
                dist.broadcast(self.codebook, 0)
            self.ema_sum[dead] = self.codebook[dead] * share
            self.ema_count[dead] = share

    def forward(self, z_e: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, dict]:
        """Quantise (B, D, h, w) encoder outputs.

        Returns:
            z_q: (B, D, h, w) straight-through quantised codes.
            ids: (B, h, w) int64 token ids.
            stats: ``commit`` loss (scalar tensor), ``perplexity`` and ``usage`` (floats).
        """
        B, D, h, w = z_e.shape
        with torch.autocast(z_e.device.type, enabled=False):  # distances need full precision
            z = z_e.float().permute(0, 2, 3, 1).reshape(-1, D)  # (B*h*w, D)
            ids = self.nearest(z)  # (B*h*w,)
            if self.training:
                self._update(z.detach(), ids)
                ids = self.nearest(z)
            q = self.codebook[ids]  # (B*h*w, D)
            commit = F.mse_loss(z, q.detach())
            q = z + (q - z).detach()  # straight-through estimator
        z_q = q.view(B, h, w, D).permute(0, 3, 1, 2).to(z_e.dtype)  # (B, D, h, w)
        with torch.no_grad():
            p = torch.bincount(ids, minlength=self.size).float() / ids.numel()  # (K,)
            perplexity = float(torch.exp(-(p * torch.log(p + 1e-10)).sum()))
            usage = float((p > 0).float().mean())  # fraction of codes used by this batch
        return z_q, ids.view(B, h, w), {"commit": commit, "perplexity": perplexity,
                                        "usage": usage}


@dataclass
class TokenizerOutput:
    """Reconstruction of a ROC map batch.

    Attributes:
        roc: (B, 3, R, R) decoded coordinates. mask_logit: (B, 1, R, R).
        ids: (B, h, w) token ids. commit: scalar commitment loss.
        perplexity: codebook perplexity of this batch. usage: fraction of live codes.
    """

    roc: torch.Tensor
    mask_logit: torch.Tensor
    ids: torch.Tensor
    commit: torch.Tensor
    perplexity: float = 0.0
    usage: float = 0.0
    extras: dict = field(default_factory=dict)


class VQTokenizer(nn.Module):
    """VQ-VAE over (B, 4, R, R) ROC + mask maps; 16x downsampling to (B, grid, grid) tokens."""

    def __init__(self, config: TokenizerConfig = TokenizerConfig()):
        super().__init__()
        self.config = config
        ch = list(config.channels)
        # Encoder: stride-2 convolutions, a residual block after each.
        enc: list[nn.Module] = []
        c_prev = 4
        for c in ch:
            enc += [nn.Conv2d(c_prev, c, 4, stride=2, padding=1)]
            enc += [ResBlock(c) for _ in range(config.res_blocks)]
            c_prev = c
        enc += [_norm(c_prev), nn.SiLU(), nn.Conv2d(c_prev, config.code_dim, 1)]
        self.encoder = nn.Sequential(*enc)
        self.quantizer = EMAQuantizer(config.codebook_size, config.code_dim, config.ema_decay,
                                      config.dead_code_fraction)
        # Decoder: mirror with transposed convolutions.
        dec: list[nn.Module] = [nn.Conv2d(config.code_dim, ch[-1], 3, padding=1)]
        rev = ch[::-1] + [ch[0]]
        for c_in, c_out in zip(rev[:-1], rev[1:]):
            dec += [ResBlock(c_in) for _ in range(config.res_blocks)]
            dec += [_norm(c_in), nn.SiLU(), nn.ConvTranspose2d(c_in, c_out, 4, stride=2, padding=1)]
        dec += [_norm(ch[0]), nn.SiLU(), nn.Conv2d(ch[0], 4, 3, padding=1)]
        self.decoder = nn.Sequential(*dec)

    @property
    def codebook(self) -> torch.Tensor:
        """(K, code_dim) code vectors."""
        return self.quantizer.codebook

    def _check(self, roc4: torch.Tensor) -> None:
        R = self.config.resolution
        if roc4.dim() != 4 or roc4.shape[1] != 4 or roc4.shape[2:] != (R, R):
            raise ValueError(f"roc4: expected (B, 4, {R}, {R}), got {tuple(roc4.shape)}")

    def encode(self, roc4: torch.Tensor) -> torch.Tensor:
        """(B, 4, R, R) -> (B, code_dim, grid, grid) continuous encoder output."""
        self._check(roc4)
        x = torch.cat([roc4[:, :3] * 2 - 1, roc4[:, 3:] * 2 - 1], dim=1)  # (B, 4, R, R) ~[-1, 1]
        return self.encoder(x)

    def decode_codes(self, z_q: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """(B, code_dim, grid, grid) -> roc (B, 3, R, R), mask_logit (B, 1, R, R)."""
        out = self.decoder(z_q).float()  # (B, 4, R, R)
        return (out[:, :3] + 1) / 2, out[:, 3:]

    def decode_ids(self, ids: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Token ids (B, T) or (B, grid, grid) -> roc (B, 3, R, R), mask_logit (B, 1, R, R)."""
        g = self.config.grid
        ids = ids.reshape(ids.shape[0], g, g)  # (B, g, g)
        z_q = self.codebook[ids].permute(0, 3, 1, 2)  # (B, code_dim, g, g)
        return self.decode_codes(z_q)

    @torch.no_grad()
    def tokenize(self, roc4: torch.Tensor) -> torch.Tensor:
        """(B, 4, R, R) -> (B, T) int64 token ids (row-major over the grid)."""
        z = self.encode(roc4).float()  # (B, D, g, g)
        B, D = z.shape[:2]
        with torch.autocast(z.device.type, enabled=False):
            ids = self.quantizer.nearest(z.permute(0, 2, 3, 1).reshape(-1, D))  # (B*T,)
        return ids.view(B, -1)  # (B, T)

    def forward(self, roc4: torch.Tensor) -> TokenizerOutput:
        z_q, ids, stats = self.quantizer(self.encode(roc4))
        roc, mask_logit = self.decode_codes(z_q)
        return TokenizerOutput(roc=roc, mask_logit=mask_logit, ids=ids, commit=stats["commit"],
                               perplexity=stats["perplexity"], usage=stats["usage"])

    def loss(self, roc4: torch.Tensor, out: TokenizerOutput) -> tuple[torch.Tensor, dict]:
        """L1 on coordinates inside the true mask + BCE on the mask + commitment.

        Returns:
            loss (scalar) and floats for logging: ``l1``, ``bce``, ``commit``.
        """
        target, valid = roc4[:, :3], roc4[:, 3:]  # (B, 3, R, R), (B, 1, R, R)
        l1 = ((out.roc - target).abs() * valid).sum() / (3 * valid.sum()).clamp(min=1)
        bce = F.binary_cross_entropy_with_logits(out.mask_logit, valid)
        loss = l1 + 0.1 * bce + self.config.commitment * out.commit
        return loss, {"l1": l1.item(), "bce": bce.item(), "commit": out.commit.item()}


def reconstruction_error(roc_pred: torch.Tensor, mask_logit: torch.Tensor, roc4: torch.Tensor,
                         diameter_m: torch.Tensor) -> dict[str, float]:
    """Reconstruction quality of a batch, in the units a pose cares about.

    ``S^-1`` scales by the diameter, so a coordinate error ``e`` (normalised units) is ``e * d``
    metres.

    Args:
        roc_pred: (B, 3, R, R); mask_logit: (B, 1, R, R); roc4: (B, 4, R, R) ground truth;
        diameter_m: (B,) the ROC frames' diameters in metres.

    Returns:
        ``error_mm`` (mean per-pixel euclidean error over true object pixels), ``error_frac_d``
        (the same as a fraction of the diameter), ``mask_iou``.
    """
    valid = roc4[:, 3] > 0.5  # (B, R, R)
    err = (roc_pred - roc4[:, :3]).norm(dim=1)  # (B, R, R) normalised units
    n = valid.sum().clamp(min=1)
    frac = float((err * valid).sum() / n)
    mm = float((err * diameter_m.view(-1, 1, 1) * 1000.0 * valid).sum() / n)
    pred = mask_logit[:, 0] > 0
    iou = float((pred & valid).sum() / (pred | valid).sum().clamp(min=1))
    return {"error_mm": mm, "error_frac_d": frac, "mask_iou": iou}


TOKENIZER_KIND = "tokenizer"


def tokenizer_checkpoint(tok: VQTokenizer) -> tuple[dict[str, torch.Tensor], dict]:
    """``(tensors, config)`` of a tokenizer checkpoint (see :mod:`coordar.checkpoint`)."""
    return dict(tok.state_dict()), {"tokenizer": tok.config.to_dict()}


def save_tokenizer(tok: VQTokenizer, path, half: bool = True, meta: dict | None = None) -> None:
    """Write a tokenizer checkpoint ``path.safetensors`` + ``path.json`` (fp16 by default)."""
    from coordar.checkpoint import save_checkpoint

    tensors, config = tokenizer_checkpoint(tok)
    save_checkpoint(path, tensors, kind=TOKENIZER_KIND, config=config, meta=meta, half=half)


def load_tokenizer(path, device: torch.device | str = "cpu") -> VQTokenizer:
    """Read a tokenizer checkpoint (a run's ``model`` checkpoint or one saved by
    :func:`save_tokenizer`), or the frozen tokenizer inside a CoordAR estimator checkpoint (the
    shipped one, say: an estimator trained on its token ids can start from scratch around it);
    returns it in eval mode.

    Raises:
        CheckpointError: missing, truncated or mismatched files.
    """
    from coordar.checkpoint import (
        checkpoint_paths, load_checkpoint_config, load_checkpoint_tensors, load_state_into,
    )
    from coordar.errors import CheckpointError
    from coordar.nn.model import MODEL_KIND  # the model module imports this one

    header = load_checkpoint_config(path)
    if header["kind"] not in (TOKENIZER_KIND, MODEL_KIND):
        raise CheckpointError(f"{checkpoint_paths(path)[1]}: holds a {header['kind']!r} "
                              f"checkpoint, expected {TOKENIZER_KIND!r} or {MODEL_KIND!r}")
    inside = header["kind"] == MODEL_KIND
    try:
        config = header["config"]["model"] if inside else header["config"]
        cfg = TokenizerConfig.from_dict(config["tokenizer"])
    except (KeyError, TypeError) as exc:
        raise CheckpointError(
            f"{checkpoint_paths(path)[1]}: bad tokenizer config ({exc})") from None
    tok = VQTokenizer(cfg)
    tensors = load_checkpoint_tensors(path)
    if inside:
        tensors = {k[len("tokenizer."):]: v for k, v in tensors.items()
                   if k.startswith("tokenizer.")}
    load_state_into(tok, tensors, checkpoint_paths(path)[0])
    return tok.to(device).eval()
