"""Network inputs: batched ROC maps, query-geometry maps and image tensors, in torch.

These are the batched, differentiable-free torch twins of :mod:`coordar.geometry.roc` (same
formulas, same conventions, checked against it in ``tests/nn/test_inputs.py``), so that training
can build ROC maps on the fly after augmenting depth, and inference keeps everything on the
model's device.

Tensor layout inside the network (NCHW float32):

- ``rgb``: (B, 3, R, R), ImageNet-normalised.
- ROC-like maps: (B, 4, R, R) = three normalised coordinates (background 0) + the valid mask
  (1 object, 0 background). Used for the reference ROC map ``X_R`` (reference points in the
  reference frame ``S``), the query-geometry map (query points in the query's *own* frame
  ``S_Q``, an extra input beyond the paper) and the target ``X_Q`` (query points mapped by
  ``T_ref_query`` into the reference camera and normalised by the reference ``S``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import torch

from coordar.errors import InputError

RGB_MEAN = (0.485, 0.456, 0.406)
RGB_STD = (0.229, 0.224, 0.225)


@dataclass
class RocFrames:
    """Batched normalisations ``S p = (p - center) / diameter + 0.5``.

    Attributes:
        center: (B, 3) metres in the view's camera frame.
        diameter: (B,) metres.
    """

    center: torch.Tensor
    diameter: torch.Tensor

    def to_roc(self, points: torch.Tensor) -> torch.Tensor:
        """(B, ..., 3) camera metres -> (B, ..., 3) normalised coordinates."""
        shape = (points.shape[0],) + (1,) * (points.dim() - 2)
        return (points - self.center.view(*shape, 3)) / self.diameter.view(*shape, 1) + 0.5

    def from_roc(self, roc: torch.Tensor) -> torch.Tensor:
        """``S^-1``: (B, ..., 3) normalised coordinates -> (B, ..., 3) camera metres."""
        shape = (roc.shape[0],) + (1,) * (roc.dim() - 2)
        return (roc - 0.5) * self.diameter.view(*shape, 1) + self.center.view(*shape, 3)


@dataclass
class NetworkInputs:
    """Everything the network reads for a batch of reference/query pairs.

    Attributes:
        ref_rgb, qry_rgb: (B, 3, R, R) normalised images.
        ref_roc: (B, 4, R, R) reference ROC map + mask.
        qry_geo: (B, 4, R, R) the query's own normalised points + mask.
        ref_frames: the reference normalisation ``S`` (what a predicted ROC map is in).
    """

    ref_rgb: torch.Tensor
    ref_roc: torch.Tensor
    qry_rgb: torch.Tensor
    qry_geo: torch.Tensor
    ref_frames: RocFrames

    @property
    def batch_size(self) -> int:
        return self.ref_rgb.shape[0]


def _check_batch(name: str, t: torch.Tensor, ndim: int) -> None:
    if t.dim() != ndim:
        raise InputError(f"{name}: expected {ndim} dimensions, got shape {tuple(t.shape)}")


def xyz_map(depth: torch.Tensor, K: torch.Tensor) -> torch.Tensor:
    """Back-project every pixel: (B, H, W) depth metres, (B, 3, 3) K -> (B, H, W, 3) metres.

    Pixel centres at integer coordinates, OpenCV convention (as :func:`depth_to_xyz_map`).
    """
    _check_batch("depth", depth, 3)
    B, H, W = depth.shape
    v, u = torch.meshgrid(
        torch.arange(H, device=depth.device, dtype=depth.dtype),
        torch.arange(W, device=depth.device, dtype=depth.dtype), indexing="ij")  # (H, W) each
    fx, fy = K[:, 0, 0].view(B, 1, 1), K[:, 1, 1].view(B, 1, 1)
    cx, cy = K[:, 0, 2].view(B, 1, 1), K[:, 1, 2].view(B, 1, 1)
    x = (u - cx) * depth / fx  # (B, H, W)
    y = (v - cy) * depth / fy  # (B, H, W)
    return torch.stack([x, y, depth], dim=-1)  # (B, H, W, 3)


def masked_median(values: torch.Tensor, valid: torch.Tensor) -> torch.Tensor:
    """Median over the valid entries, numpy's definition (mean of the two middle values).

    Args:
        values: (B, N, C); valid: (B, N) bool.

    Returns:
        (B, C); rows without a valid entry give NaN.
    """
    B, N, C = values.shape
    nan = torch.full((), float("nan"), dtype=values.dtype, device=values.device)
    filled = torch.where(valid[..., None], values, nan).transpose(1, 2).contiguous()  # (B, C, N)
    lo = filled.nanmedian(dim=2).values  # (B, C) element (n-1)//2 of the sorted valid values
    hi = -(-filled).nanmedian(dim=2).values  # (B, C) element n//2
    return 0.5 * (lo + hi)


def estimate_roc_frames(depth: torch.Tensor, mask: torch.Tensor, K: torch.Tensor) -> RocFrames:
    """Batched :func:`coordar.geometry.roc.estimate_roc_frame`.

    ``center`` = per-axis median of the valid masked points; ``diameter`` = median valid depth x
    the mask box diagonal (pixels) / mean focal length. A view with no valid pixel gets centre 0
    and diameter 1 (its maps are all background anyway).
    """
    B, H, W = depth.shape
    valid = mask & (depth > 0)  # (B, H, W)
    xyz = xyz_map(depth, K).view(B, H * W, 3)
    center = masked_median(xyz, valid.view(B, H * W))  # (B, 3)
    d_median = masked_median(depth.view(B, H * W, 1), valid.view(B, H * W)).squeeze(1)  # (B,)
    rows, cols = mask.any(dim=2), mask.any(dim=1)  # (B, H), (B, W)
    ar_h = torch.arange(H, device=depth.device)
    ar_w = torch.arange(W, device=depth.device)
    h = torch.where(rows, ar_h, -1).amax(1) - torch.where(rows, ar_h, H).amin(1) + 1  # (B,)
    w = torch.where(cols, ar_w, -1).amax(1) - torch.where(cols, ar_w, W).amin(1) + 1  # (B,)
    diag = torch.hypot(w.to(depth.dtype), h.to(depth.dtype))
    diameter = d_median * diag / ((K[:, 0, 0] + K[:, 1, 1]) / 2.0)
    ok = valid.view(B, -1).any(dim=1) & (diameter > 0)
    center = torch.where(ok[:, None], center, torch.zeros_like(center))
    diameter = torch.where(ok, diameter, torch.ones_like(diameter))
    return RocFrames(center=center, diameter=diameter)


def roc_maps(depth: torch.Tensor, mask: torch.Tensor, K: torch.Tensor, frames: RocFrames,
             T_ref_cam: torch.Tensor | None = None) -> torch.Tensor:
    """Batched :func:`coordar.geometry.roc.roc_map`, as a 4-channel tensor.

    Args:
        depth: (B, H, W) metres; mask: (B, H, W) bool; K: (B, 3, 3).
        frames: the normalisation ``S`` (of the reference view).
        T_ref_cam: optional (B, 4, 4) from this camera into the reference camera.

    Returns:
        (B, 4, H, W): normalised coordinates (0 at background) and the valid mask.
    """
    B, H, W = depth.shape
    xyz = xyz_map(depth, K)  # (B, H, W, 3)
    if T_ref_cam is not None:
        R, t = T_ref_cam[:, :3, :3].to(xyz.dtype), T_ref_cam[:, :3, 3].to(xyz.dtype)
        xyz = torch.einsum("bij,bhwj->bhwi", R, xyz) + t.view(B, 1, 1, 3)  # (B, H, W, 3)
    roc = frames.to_roc(xyz)  # (B, H, W, 3)
    valid = (mask & (depth > 0)).unsqueeze(-1)  # (B, H, W, 1)
    roc = torch.where(valid, roc, torch.zeros_like(roc))
    return torch.cat([roc, valid.to(roc.dtype)], dim=-1).permute(0, 3, 1, 2).contiguous()


def normalise_rgb(rgb: torch.Tensor) -> torch.Tensor:
    """(B, H, W, 3) uint8 (or float 0..255) -> (B, 3, H, W) ImageNet-normalised float32."""
    x = rgb.permute(0, 3, 1, 2).float() / 255.0  # (B, 3, H, W)
    mean = torch.tensor(RGB_MEAN, device=x.device).view(1, 3, 1, 1)
    std = torch.tensor(RGB_STD, device=x.device).view(1, 3, 1, 1)
    return (x - mean) / std


def _view_inputs(prefix: str, rgb: torch.Tensor, depth: torch.Tensor, mask: torch.Tensor,
                 K: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, RocFrames]:
    """(B, 3, R, R) normalised image, (B, 4, R, R) ROC map + mask in the views' own frames, and
    those frames, of a batch of cropped views."""
    for name, t, nd in [("rgb", rgb, 4), ("depth", depth, 3), ("mask", mask, 3), ("K", K, 3)]:
        _check_batch(f"{prefix}_{name}", t, nd)
    depth, mask, K = depth.float(), mask.bool(), K.float()
    frames = estimate_roc_frames(depth, mask, K)
    return normalise_rgb(rgb), roc_maps(depth, mask, K, frames), frames


def reference_inputs(rgb: torch.Tensor, depth: torch.Tensor, mask: torch.Tensor,
                     K: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, RocFrames]:
    """What the network reads of cropped references: ``(ref_rgb, ref_roc, ref_frames)`` of
    :class:`NetworkInputs`, from (B, R, R, 3) uint8 ``rgb``, (B, R, R) float metres ``depth``
    (0 invalid), (B, R, R) bool ``mask`` and (B, 3, 3) crop intrinsics ``K``."""
    return _view_inputs("ref", rgb, depth, mask, K)


def query_inputs(rgb: torch.Tensor, depth: torch.Tensor, mask: torch.Tensor,
                 K: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """What the network reads of cropped queries: ``(qry_rgb, qry_geo)`` of
    :class:`NetworkInputs` (the arrays as for :func:`reference_inputs`)."""
    qry_rgb, qry_geo, _ = _view_inputs("qry", rgb, depth, mask, K)
    return qry_rgb, qry_geo


def make_inputs(ref_rgb: torch.Tensor, ref_depth: torch.Tensor, ref_mask: torch.Tensor,
                ref_K: torch.Tensor, qry_rgb: torch.Tensor, qry_depth: torch.Tensor,
                qry_mask: torch.Tensor, qry_K: torch.Tensor) -> NetworkInputs:
    """Build :class:`NetworkInputs` from cropped views (all tensors on one device).

    Args:
        ref_rgb, qry_rgb: (B, R, R, 3) uint8; *_depth: (B, R, R) float metres, 0 invalid;
        *_mask: (B, R, R) bool; *_K: (B, 3, 3) crop intrinsics.
    """
    ref_rgb, ref_roc, ref_frames = reference_inputs(ref_rgb, ref_depth, ref_mask, ref_K)
    qry_rgb, qry_geo = query_inputs(qry_rgb, qry_depth, qry_mask, qry_K)
    return NetworkInputs(ref_rgb=ref_rgb, ref_roc=ref_roc, qry_rgb=qry_rgb, qry_geo=qry_geo,
                         ref_frames=ref_frames)


def target_roc(qry_depth: torch.Tensor, qry_mask: torch.Tensor, qry_K: torch.Tensor,
               T_ref_query: torch.Tensor, ref_frames: RocFrames) -> torch.Tensor:
    """Ground-truth ``X_Q`` (B, 4, R, R): query points in the reference camera, normalised by
    the reference ``S``, plus the query's valid mask."""
    return roc_maps(qry_depth.float(), qry_mask.bool(), qry_K.float(), ref_frames,
                    T_ref_cam=T_ref_query.float())


def to_tensor(x, device: torch.device | str | None = None) -> torch.Tensor:
    """numpy array or tensor -> tensor on ``device`` (dtype kept)."""
    if isinstance(x, torch.Tensor):
        return x.to(device) if device is not None else x
    return torch.from_numpy(np.ascontiguousarray(x)).to(device)


def stack_views(views: list, device: torch.device | str | None = None) -> dict[str, torch.Tensor]:
    """Stack cropped views (anything with ``rgb, depth, mask, K``, e.g. ``CroppedView``) into
    ``{"rgb": (B,R,R,3) uint8, "depth": (B,R,R), "mask": (B,R,R), "K": (B,3,3)}`` tensors."""
    if not views:
        raise InputError("views: expected at least one view")
    return {
        "rgb": to_tensor(np.stack([v.rgb for v in views]), device),
        "depth": to_tensor(np.stack([v.depth for v in views]).astype(np.float32), device),
        "mask": to_tensor(np.stack([v.mask for v in views]).astype(bool), device),
        "K": to_tensor(np.stack([v.K for v in views]).astype(np.float32), device),
    }
