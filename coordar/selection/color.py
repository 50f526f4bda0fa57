"""Comparing colours where a hypothesis puts the references' surface on the query's: their
agreement, and how much it may count given how textured the object is.
"""

from __future__ import annotations

import numpy as np

from coordar.errors import InputError
from coordar.selection.config import SelectionConfig


def color_agreement(colors_a: np.ndarray, colors_b: np.ndarray,
                    min_count: int = SelectionConfig.min_color_pairs) -> float:
    """How well two sets of colours match, pair by pair: (1 + NCC) / 2 in [0, 1].

    NCC is the normalised cross-correlation per channel (mean over R, G, B): it ignores a gain
    and an offset per channel, so the different lighting of reference and query views matters
    less than where the texture lands (and either set may be in [0, 1] or 0-255). Fewer than
    ``min_count`` pairs give the neutral 0.5.

    Args:
        colors_a, colors_b: (M, 3) colours (float or uint8), row i of one paired with row i of
            the other.
    """
    if len(colors_a) != len(colors_b):
        raise InputError(f"colors: {len(colors_a)} and {len(colors_b)} rows do not pair up")
    if len(colors_a) < min_count:
        return 0.5
    a = np.asarray(colors_a, np.float64) - np.mean(colors_a, axis=0)
    b = np.asarray(colors_b, np.float64) - np.mean(colors_b, axis=0)
    ncc = (a * b).sum(axis=0) / np.sqrt((a * a).sum(axis=0) * (b * b).sum(axis=0) + 1e-12)
    return float((1.0 + ncc.mean()) / 2.0)


def texture_weight(colors: np.ndarray,
                   chroma_floor: float = SelectionConfig.chroma_floor) -> float:
    """How much the colour term may count, in [0, 1]: ``s^2 / (s^2 + chroma_floor^2)``.

    ``s`` is the standard deviation of the chromaticity ``(r, g) / (r + g + b)`` of the
    references' surface colours (mean over the two channels), which shading does not change: a
    texture-less object under one light has ``s`` near 0 and gets a weight near 0, a textured
    one a weight near 1 (``SelectionConfig.chroma_floor``).

    Args:
        colors: (N, 3) float RGB of the references' points, in [0, 1] or shading-free (a
            common factor per point leaves the chromaticity as it is).
    """
    colors = np.asarray(colors, np.float64)
    if len(colors) < 2:
        return 0.0
    chroma = colors[:, :2] / (colors.sum(axis=1, keepdims=True) + 1e-3)
    s2 = float(chroma.std(axis=0).mean()) ** 2
    return s2 / (s2 + chroma_floor ** 2)
