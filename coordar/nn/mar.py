"""Masked autoregressive decoder over the token grid, and its sampler.

The decoder sees the 8 x 8 grid of ROC token ids with some positions *masked* (unknown), and
predicts a distribution over the codebook at every position. Known tokens are embedded from the
tokenizer's codebook (``token_proj(codebook[id])``, the codebook itself frozen and shared with
the tokenizer); unknown ones are a learned mask token. Every block is conditioned on the
position-aligned fused query features: block ``i`` reads ``x + cond_proj_i(cond)``.

Training (:meth:`MaskedARDecoder.sample_mask`): one mask ratio per batch drawn near 1 (a normal
centred at 1, truncated to ``[ratio_min, 1]``), a random order per sample; at least one token is
always masked; the loss is cross-entropy on the masked positions.

Inference (:meth:`MaskedARDecoder.generate`): ``steps`` passes (1 to 64). The schedule says how
many tokens are still masked after each pass (cosine: ``cos(pi/2 * s / steps)``, linear:
``1 - s / steps``), :func:`reveal_counts` turns that into how many are committed per pass (each
pass at least one, all of them exactly once in total). The order says which: a random permutation,
raster order, or the most confident first. Tokens are argmax or sampled with a temperature; the
probability of every committed token (under the untempered softmax at the pass that committed it)
is kept as its confidence.
"""

from __future__ import annotations

import math

import torch
import torch.nn as nn
import torch.nn.functional as F

from coordar.nn.encoders import Block

SCHEDULES = ("cosine", "linear")
ORDERS = ("random", "raster", "confidence")


def masked_fraction(s: int, steps: int, schedule: str) -> float:
    """Fraction of tokens still masked after ``s`` of ``steps`` passes (1 at s = 0, 0 at the end)."""
    t = s / steps
    if schedule == "cosine":
        return math.cos(math.pi / 2 * t)
    if schedule == "linear":
        return 1.0 - t
    raise ValueError(f"schedule: expected one of {SCHEDULES}, got {schedule!r}")


def reveal_counts(num_tokens: int, steps: int, schedule: str = "cosine") -> list[int]:
    """How many tokens each pass commits: ``steps`` positive integers summing to ``num_tokens``.

    Raises:
        ValueError: ``steps`` outside ``1..num_tokens`` or an unknown schedule.
    """
    if not 1 <= steps <= num_tokens:
        raise ValueError(f"steps: expected 1 to {num_tokens}, got {steps}")
    counts, remaining = [], num_tokens
    for s in range(steps):
        left = int(math.floor(num_tokens * masked_fraction(s + 1, steps, schedule) + 1e-9))
        left = min(left, remaining - 1)  # commit at least one now
        left = max(left, steps - s - 1)  # and leave at least one for every later pass
        counts.append(remaining - left)
        remaining = left
    return counts


def generation_order(batch: int, num_tokens: int, order: str, device: torch.device,
                     generator: torch.Generator | None = None) -> torch.Tensor:
    """(B, T) positions in the order they are generated (``random`` or ``raster``)."""
    if order == "raster":
        return torch.arange(num_tokens, device=device).expand(batch, num_tokens)
    if order == "random":
        gen_dev = generator.device if generator is not None else device
        noise = torch.rand(batch, num_tokens, generator=generator, device=gen_dev)
        return noise.argsort(dim=1).to(device)  # (B, T)
    raise ValueError(f"order: expected 'random' or 'raster' here, got {order!r}")


class MaskedARDecoder(nn.Module):
    """Transformer over ``num_tokens`` token positions; logits over ``codebook_size`` codes."""

    def __init__(self, width: int, depth: int, heads: int, num_tokens: int, codebook_size: int,
                 code_dim: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.num_tokens, self.codebook_size = num_tokens, codebook_size
        self.token_proj = nn.Linear(code_dim, width)
        self.mask_token = nn.Parameter(torch.zeros(1, 1, width))
        self.pos = nn.Parameter(torch.zeros(1, num_tokens, width))
        nn.init.trunc_normal_(self.mask_token, std=0.02)
        nn.init.trunc_normal_(self.pos, std=0.02)
        self.cond_proj = nn.ModuleList([nn.Linear(width, width) for _ in range(depth)])
        self.blocks = nn.ModuleList([Block(width, heads, mlp_ratio) for _ in range(depth)])
        self.ln = nn.LayerNorm(width)
        self.head = nn.Linear(width, codebook_size)

    # --- training ----------------------------------------------------------------------
    def sample_mask(self, batch: int, generator: torch.Generator, ratio_min: float = 0.7,
                    ratio_std: float = 0.25, device: torch.device | str = "cpu",
                    full_prob: float = 0.0) -> torch.Tensor:
        """(B, T) bool, True = masked: one ratio for the batch, a random order per sample.

        The ratio is ``1 - |N(0, ratio_std)|`` resampled until it is >= ``ratio_min``; the number
        masked is ``ceil(ratio * T)``, at least 1. ``ratio_min = 1`` masks every position (the
        "parallel" ablation: every token predicted at once, as one-step generation does), and
        so does a batch drawn with probability ``full_prob`` (both conditions in one training).
        """
        if not 0.0 <= ratio_min <= 1.0:
            raise ValueError(f"ratio_min: expected a value in [0, 1], got {ratio_min}")
        if not 0.0 <= full_prob <= 1.0:
            raise ValueError(f"full_prob: expected a probability in [0, 1], got {full_prob}")
        T = self.num_tokens
        r = 1.0
        # drawn only when asked for, so runs without it keep their random streams
        full = full_prob > 0.0 and float(torch.rand((), generator=generator)) < full_prob
        while ratio_min < 1.0 and not full:
            r = 1.0 - abs(float(torch.randn((), generator=generator))) * ratio_std
            if r >= ratio_min:
                break
        n_masked = max(1, math.ceil(r * T))
        rank = torch.rand(batch, T, generator=generator).argsort(1).argsort(1)  # (B, T)
        return (rank < n_masked).to(device)

    def forward(self, ids: torch.Tensor, masked: torch.Tensor, cond: torch.Tensor,
                codebook: torch.Tensor) -> torch.Tensor:
        """Logits for every position.

        Args:
            ids: (B, T) int64 token ids (ignored where masked). masked: (B, T) bool.
            cond: (B, T, C) fused query features. codebook: (K, code_dim) tokenizer codes.

        Returns:
            (B, T, K) logits.
        """
        tok = self.token_proj(codebook[ids.clamp(0, self.codebook_size - 1)])  # (B, T, C)
        x = torch.where(masked[..., None], self.mask_token.to(tok.dtype), tok)  # (B, T, C)
        x = x + self.pos  # (B, T, C)
        for proj, blk in zip(self.cond_proj, self.blocks):
            x = blk(x + proj(cond))  # (B, T, C)
        return self.head(self.ln(x))  # (B, T, K)

    @staticmethod
    def loss(logits: torch.Tensor, target: torch.Tensor, masked: torch.Tensor
             ) -> tuple[torch.Tensor, torch.Tensor]:
        """Cross-entropy on the masked positions; returns (loss, token accuracy).

        Args:
            logits: (B, T, K). target: (B, T) int64 true ids. masked: (B, T) bool.
        """
        lg = logits[masked].float()  # (M, K)
        tg = target[masked]  # (M,)
        acc = (lg.argmax(-1) == tg).float().mean()
        return F.cross_entropy(lg, tg), acc

    # --- inference ---------------------------------------------------------------------
    @torch.no_grad()
    def generate(self, cond: torch.Tensor, codebook: torch.Tensor, steps: int = 1,
                 schedule: str = "cosine", order: str = "random", temperature: float = 0.0,
                 generator: torch.Generator | None = None, on_step=None
                 ) -> tuple[torch.Tensor, torch.Tensor]:
        """Generate every token of the grid in ``steps`` passes.

        Args:
            cond: (B, T, C) fused query features. codebook: (K, code_dim).
            steps: passes, 1..T. schedule: ``cosine`` or ``linear``.
            order: ``random`` (a permutation per sample, from ``generator``), ``raster``, or
                ``confidence`` (the most probable masked tokens first, MaskGIT-style).
            temperature: 0 = argmax; > 0 samples from ``softmax(logits / temperature)``.
            generator: a ``torch.Generator`` on ``cond``'s device, for random order and sampling.
            on_step: optional callback ``on_step(step, ids, probs, known, new, pick)`` after each
                pass (``step`` from 0; ``new``: (B, T) bool committed by this pass; ``pick``:
                (B, T) this pass's choice for every position); for visualising the passes. The
                tensors are the loop's own: copy what you keep.

        Returns:
            ids: (B, T) int64 token ids. probs: (B, T) float32 confidence of each token.
        """
        if order not in ORDERS:
            raise ValueError(f"order: expected one of {ORDERS}, got {order!r}")
        if temperature < 0:
            raise ValueError(f"temperature: must be >= 0, got {temperature}")
        B, T, dev = cond.shape[0], self.num_tokens, cond.device
        counts = reveal_counts(T, steps, schedule)
        ids = torch.zeros(B, T, dtype=torch.long, device=dev)
        probs = torch.zeros(B, T, dtype=torch.float32, device=dev)
        known = torch.zeros(B, T, dtype=torch.bool, device=dev)
        fixed = None if order == "confidence" else generation_order(B, T, order, dev, generator)
        start, step_index = 0, 0
        for k in counts:
            logits = self.forward(ids, ~known, cond, codebook).float()  # (B, T, K)
            p = logits.softmax(dim=-1)  # (B, T, K)
            if temperature > 0:
                q = (logits / temperature).softmax(dim=-1).view(B * T, -1)  # (B*T, K)
                pick = torch.multinomial(q, 1, generator=generator).view(B, T)  # (B, T)
            else:
                pick = logits.argmax(dim=-1)  # (B, T)
            p_pick = p.gather(-1, pick[..., None]).squeeze(-1)  # (B, T)
            if fixed is None:
                score = torch.where(known, torch.full_like(p_pick, -1.0), p_pick)  # (B, T)
                pos = score.topk(k, dim=1).indices  # (B, k)
            else:
                pos = fixed[:, start:start + k]  # (B, k)
            before = known.clone() if on_step is not None else None
            ids.scatter_(1, pos, pick.gather(1, pos))
            probs.scatter_(1, pos, p_pick.gather(1, pos))
            known.scatter_(1, pos, True)
            start += k
            if on_step is not None:
                on_step(step_index, ids, probs, known, known & ~before, pick)
            step_index += 1
        return ids, probs
