"""Fusion of the query with the reference (the paper's modality-decoupled fusion blocks).

Each :class:`FusionBlock` updates the query tokens ``x``:

1. self-attention over the query tokens;
2. cross-attention whose *affinity* is between the query tokens (queries) and the reference RGB
   features (keys), and whose *values* are the reference ROC features: each query token gathers
   the reference coordinates of the reference patches that look like it;
3. an MLP.

Positional encodings: a learned embedding is added to the query tokens and to the reference keys
(both 8 x 8 grids) before the stack, so affinity can use where a patch is as well as what it looks
like. Reference features are normalised once and shared by every block.
"""

from __future__ import annotations

import torch
import torch.nn as nn

from coordar.nn.encoders import MLP, Attention


class FusionBlock(nn.Module):
    def __init__(self, width: int, heads: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.ln_self = nn.LayerNorm(width)
        self.self_attn = Attention(width, heads)
        self.ln_cross = nn.LayerNorm(width)
        self.cross_attn = Attention(width, heads)
        self.ln_mlp = nn.LayerNorm(width)
        self.mlp = MLP(width, mlp_ratio)

    def forward(self, x: torch.Tensor, ref_rgb: torch.Tensor, ref_roc: torch.Tensor
                ) -> torch.Tensor:
        """x: (B, Tq, C) query tokens; ref_rgb (keys), ref_roc (values): (B, Tr, C)."""
        h = self.ln_self(x)  # (B, Tq, C)
        x = x + self.self_attn(h, h, h)  # (B, Tq, C)
        x = x + self.cross_attn(self.ln_cross(x), ref_rgb, ref_roc)  # (B, Tq, C)
        return x + self.mlp(self.ln_mlp(x))  # (B, Tq, C)


class Fusion(nn.Module):
    """``depth`` fusion blocks; returns the fused query features (B, Tq, C), position-aligned
    with the query's token grid."""

    def __init__(self, width: int, depth: int, heads: int, tokens: int, mlp_ratio: float = 4.0):
        super().__init__()
        self.pos_query = nn.Parameter(torch.zeros(1, tokens, width))
        self.pos_ref = nn.Parameter(torch.zeros(1, tokens, width))
        nn.init.trunc_normal_(self.pos_query, std=0.02)
        nn.init.trunc_normal_(self.pos_ref, std=0.02)
        self.ln_key = nn.LayerNorm(width)
        self.ln_value = nn.LayerNorm(width)
        self.blocks = nn.ModuleList([FusionBlock(width, heads, mlp_ratio) for _ in range(depth)])
        self.ln = nn.LayerNorm(width)

    def forward(self, query: torch.Tensor, ref_rgb: torch.Tensor, ref_roc: torch.Tensor
                ) -> torch.Tensor:
        x = query + self.pos_query  # (B, Tq, C)
        keys = self.ln_key(ref_rgb) + self.pos_ref  # (B, Tr, C)
        values = self.ln_value(ref_roc)  # (B, Tr, C)
        for blk in self.blocks:
            x = blk(x, keys, values)  # (B, Tq, C)
        return self.ln(x)
