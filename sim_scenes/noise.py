"""A depth-sensor noise model for simulated z-depth (structured-light / active-stereo style).

Applied to a rendered depth map (metres, 0 = invalid), it adds, in order:

1. axial noise growing with distance, ``sigma(z) = sigma_0 + k (z - z_0)^2`` (the Kinect-style
   model of Nguyen et al. 2012: about 1.2 mm at 0.5 m, 2.4 mm at 1.2 m), spatially correlated over
   a few pixels;
2. edge dropouts: pixels next to a depth discontinuity are lost with ``edge_dropout``
   probability (the sensor cannot match there);
3. random speckle dropouts at ``random_dropout`` rate;
4. disparity-like quantisation of ``quantum_m`` at 1 m, growing with z^2.

Pure numpy/OpenCV; deterministic for a given generator.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np

from coordar.validation import check_depth


@dataclass(frozen=True)
class DepthNoise:
    """Parameters of :func:`apply` (defaults: a typical short-range RGB-D camera)."""

    sigma_0_m: float = 0.0012
    sigma_k: float = 0.0019
    z_0_m: float = 0.4
    correlation_px: float = 1.5
    edge_threshold_m: float = 0.01
    edge_dropout: float = 0.5
    random_dropout: float = 0.003
    quantum_m: float = 0.0005

    def apply(self, depth: np.ndarray, rng: np.random.Generator) -> np.ndarray:
        """Return a noisy copy of ``depth`` (HxW float32 metres, 0 = invalid)."""
        return apply(depth, rng, self)


def apply(depth: np.ndarray, rng: np.random.Generator, model: DepthNoise = DepthNoise()
          ) -> np.ndarray:
    """Noisy copy of ``depth`` under ``model`` (see the module docstring)."""
    depth = check_depth(depth, require_valid=False)
    valid = depth > 0
    z = depth.astype(np.float64)
    h, w = z.shape
    noise = rng.standard_normal((h, w)).astype(np.float32)
    if model.correlation_px > 0:
        k = int(2 * np.ceil(2 * model.correlation_px) + 1)
        noise = cv2.GaussianBlur(noise, (k, k), model.correlation_px)
        noise /= max(float(noise.std()), 1e-6)
    sigma = model.sigma_0_m + model.sigma_k * (z - model.z_0_m) ** 2
    out = z + sigma * noise
    if model.quantum_m > 0:
        q = model.quantum_m * np.maximum(z, 1e-3) ** 2
        out = np.round(out / q) * q
    # edges: a large jump to any 4-neighbour (or to an invalid neighbour)
    pad = np.pad(np.where(valid, z, 0.0), 1, mode="edge")
    jump = np.zeros_like(z)
    for dv, du in ((0, 1), (2, 1), (1, 0), (1, 2)):
        jump = np.maximum(jump, np.abs(pad[dv:dv + h, du:du + w] - z))
    edges = valid & (jump > model.edge_threshold_m)
    drop = (edges & (rng.random((h, w)) < model.edge_dropout)) | (
        rng.random((h, w)) < model.random_dropout)
    out[~valid | drop] = 0.0
    return out.astype(np.float32)
