"""Transformer building blocks and the three image encoders.

- :class:`Attention`: multi-head attention with separate query / key / value inputs (self- or
  cross-attention), via ``scaled_dot_product_attention``.
- :class:`Block`: pre-norm transformer block (self-attention + MLP).
- :class:`ConvStem`: four stride-2 3x3 convolutions (128 px -> 8 x 8): small ViTs trained from
  scratch learn faster with a convolutional stem than with one 16 x 16 patchify layer.
- :class:`ViTEncoder`: stem + learned positional embedding + blocks. Used three times in
  :class:`coordar.nn.model.CoordARNet`: the RGB encoder (3 channels, shared by reference and
  query), the ROC encoder (reference ROC + mask, 4 channels) and the query-geometry encoder (the
  query's own normalised points + mask, 4 channels).
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import torch
import torch.nn as nn
import torch.nn.functional as F

from coordar.errors import CheckpointError


class Attention(nn.Module):
    """Multi-head attention ``softmax(Q K^T / sqrt(hs)) V`` with Q, K, V from separate inputs."""

    def __init__(self, width: int, heads: int):
        super().__init__()
        if width % heads:
            raise ValueError(f"width {width} is not divisible by heads {heads}")
        self.heads = heads
        self.q = nn.Linear(width, width)
        self.k = nn.Linear(width, width)
        self.v = nn.Linear(width, width)
        self.proj = nn.Linear(width, width)

    def _split(self, linear: nn.Linear, x: torch.Tensor) -> torch.Tensor:
        """(B, T, C) inputs -> (B, nh, T, hs) one projection, split into the heads."""
        B, T, C = x.shape
        return linear(x).view(B, T, self.heads, C // self.heads).transpose(1, 2)

    def forward(self, q_in: torch.Tensor, k_in: torch.Tensor, v_in: torch.Tensor) -> torch.Tensor:
        B, Tq, C = q_in.shape
        y = F.scaled_dot_product_attention(self._split(self.q, q_in), self._split(self.k, k_in),
                                           self._split(self.v, v_in))  # (B, nh, Tq, hs)
        y = y.transpose(1, 2).reshape(B, Tq, C)  # (B, Tq, C)
        return self.proj(y)

    def probabilities(self, q_in: torch.Tensor, k_in: torch.Tensor) -> torch.Tensor:
        """(B, nh, Tq, Tk) the attention weights ``softmax(Q K^T / sqrt(hs))`` that
        :meth:`forward` applies to the values (which it computes fused, without them)."""
        q, k = self._split(self.q, q_in), self._split(self.k, k_in)  # (B, nh, T, hs)
        return torch.softmax(q @ k.transpose(-1, -2) / math.sqrt(q.shape[-1]), dim=-1)


class MLP(nn.Module):
    def __init__(self, width: int, ratio: float = 4.0):
        super().__init__()
        hidden = int(width * ratio)
        self.fc1 = nn.Linear(width, hidden)
        self.fc2 = nn.Linear(hidden, width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.fc2(F.gelu(self.fc1(x)))  # (B, T, C)


class Block(nn.Module):
    """Pre-norm transformer block: ``x + SA(LN x)``, then ``x + MLP(LN x)``."""

    def __init__(self, width: int, heads: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.ln1 = nn.LayerNorm(width)
        self.attn = Attention(width, heads)
        self.ln2 = nn.LayerNorm(width)
        self.mlp = MLP(width, mlp_ratio)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        h = self.ln1(x)  # (B, T, C)
        x = x + self.attn(h, h, h)  # (B, T, C)
        return x + self.mlp(self.ln2(x))  # (B, T, C)


class ConvStem(nn.Module):
    """(B, in_ch, R, R) -> (B, (R/16)^2, width) tokens: 4 x (3x3 conv stride 2, GroupNorm,
    GELU) with channels width/8, /4, /2, 1, then a 1x1 projection."""

    def __init__(self, in_ch: int, width: int):
        super().__init__()
        chans = [in_ch, max(8, width // 8), max(8, width // 4), max(8, width // 2), width]
        layers: list[nn.Module] = []
        for c_in, c_out in zip(chans[:-1], chans[1:]):
            layers += [nn.Conv2d(c_in, c_out, 3, stride=2, padding=1, bias=False),
                       nn.GroupNorm(math.gcd(8, c_out), c_out), nn.GELU()]
        layers.append(nn.Conv2d(width, width, 1))
        self.net = nn.Sequential(*layers)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        x = self.net(x)  # (B, C, g, g)
        return x.flatten(2).transpose(1, 2)  # (B, g*g, C)


class ViTEncoder(nn.Module):
    """Conv stem + learned positional embedding + ``depth`` transformer blocks + final LayerNorm.

    Args:
        in_ch: input channels (3 RGB, 4 ROC + mask).
        width, depth, heads: transformer sizes. tokens: (R/16)^2.
    """

    def __init__(self, in_ch: int, width: int, depth: int, heads: int, tokens: int,
                 mlp_ratio: float = 4.0):
        super().__init__()
        self.stem = ConvStem(in_ch, width)
        self.pos = nn.Parameter(torch.zeros(1, tokens, width))
        nn.init.trunc_normal_(self.pos, std=0.02)
        self.blocks = nn.ModuleList([Block(width, heads, mlp_ratio) for _ in range(depth)])
        self.ln = nn.LayerNorm(width)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        """(B, in_ch, R, R) -> (B, T, width)."""
        x = self.stem(x) + self.pos  # (B, T, C)
        for blk in self.blocks:
            x = blk(x)  # (B, T, C)
        return self.ln(x)

    def load_local_weights(self, path: str | os.PathLike) -> tuple[list[str], list[str]]:
        """Initialise from a LOCAL safetensors file of a ViT with this module's parameter names
        (optionally under a common prefix such as ``rgb_encoder.``); never downloads anything.

        Tensors whose names and shapes match are copied; the rest keep their initialisation.

        Returns:
            ``(loaded, skipped)`` parameter names.

        Raises:
            CheckpointError: not a local file, unreadable, or nothing matched.
        """
        from safetensors.torch import load_file

        text = str(path)
        if "://" in text:
            raise CheckpointError(f"{text}: only local files are accepted, nothing is downloaded")
        p = Path(text)
        if not p.is_file():
            raise CheckpointError(f"{p}: pretrained ViT weights file is missing")
        try:
            tensors = load_file(str(p))
        except Exception as exc:
            raise CheckpointError(f"{p}: unreadable safetensors file ({exc})") from None
        own = self.state_dict()
        loaded, skipped = [], []
        for name, value in tensors.items():
            key = next((k for k in own if name == k or name.endswith("." + k)), None)
            if key is not None and own[key].shape == value.shape:
                own[key] = value.to(own[key].dtype)
                loaded.append(key)
            else:
                skipped.append(name)
        if not loaded:
            raise CheckpointError(f"{p}: no tensor matches the RGB encoder's names and shapes")
        self.load_state_dict(own)
        return loaded, skipped
