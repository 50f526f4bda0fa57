"""Training batches: augment raw crops, then build network inputs and targets on the fly.

Order (per sample, random draws from one ``torch.Generator`` so a seed fixes a run):

0. the query camera rolled by quarter turns about its viewing direction (``p_roll``), exactly:
   the crop's pixels permuted, its intrinsics and the relative pose turned with them;
1. crop jitter of both views (zoom and shift, intrinsics updated exactly: ``K' = A K``);
2. background: another pair's raw crop, colour noise, cleaned to black, or left raw;
3. colour jitter (brightness, contrast, saturation);
4. depth noise and dropout on the *input* depths (targets use the clean query depth);
5. reference ROC and query-geometry maps from the noisy depths; the target ``X_Q`` from the clean
   query depth in the (noisy) reference frame, which is the frame the network must predict in;
6. reference ROC corruption: random patches of the reference ROC input masked out.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F

from coordar.geometry.camera import ROLL_90, rolled_intrinsics
from coordar.nn.inputs import NetworkInputs, make_inputs, target_roc
from coordar.train.config import AugmentConfig


def _uniform(gen: torch.Generator, n: int, lo: float, hi: float) -> torch.Tensor:
    return lo + (hi - lo) * torch.rand(n, generator=gen)


def _bernoulli(gen: torch.Generator, n: int, p: float) -> torch.Tensor:
    return torch.rand(n, generator=gen) < p


def crop_jitter(rgb: torch.Tensor, depth: torch.Tensor, mask: torch.Tensor, K: torch.Tensor,
                scale: torch.Tensor, shift: torch.Tensor
                ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Zoom by ``scale`` (B,) about the crop centre and shift by ``shift`` (B, 2) pixels.

    A crop pixel ``u`` moves to ``u' = s (u - c) + c + t`` with ``c = (R - 1) / 2``; RGB is
    bilinear, depth and mask nearest; outside the old crop is black / invalid. Returns the new
    rgb (B,R,R,3) float 0..255, depth, mask and ``K' = A K``.
    """
    B, R = rgb.shape[0], rgb.shape[1]
    dev = rgb.device
    c = (R - 1) / 2.0
    s = scale.to(dev).view(B, 1, 1)
    t = shift.to(dev).view(B, 1, 1, 2)
    v, u = torch.meshgrid(torch.arange(R, device=dev, dtype=torch.float32),
                          torch.arange(R, device=dev, dtype=torch.float32), indexing="ij")
    uv = torch.stack([u, v], -1).unsqueeze(0)  # (1, R, R, 2) output pixels
    src = (uv - c - t) / s.unsqueeze(-1) + c  # (B, R, R, 2) source pixels
    grid = src / (R - 1) * 2 - 1  # (B, R, R, 2) in [-1, 1], align_corners=True
    img = rgb.permute(0, 3, 1, 2).float()  # (B, 3, R, R)
    rgb2 = F.grid_sample(img, grid, mode="bilinear", padding_mode="zeros", align_corners=True)
    dm = torch.stack([depth.float(), mask.float()], 1)  # (B, 2, R, R)
    dm2 = F.grid_sample(dm, grid, mode="nearest", padding_mode="zeros", align_corners=True)
    depth2 = dm2[:, 0]  # (B, R, R)
    mask2 = (dm2[:, 1] > 0.5) & (depth2 > 0)  # (B, R, R)
    A = torch.zeros(B, 3, 3, device=dev)
    A[:, 0, 0] = A[:, 1, 1] = scale.to(dev)
    A[:, 0, 2] = c * (1 - scale.to(dev)) + shift[:, 0].to(dev)
    A[:, 1, 2] = c * (1 - scale.to(dev)) + shift[:, 1].to(dev)
    A[:, 2, 2] = 1.0
    return rgb2.permute(0, 2, 3, 1), depth2, mask2, A @ K.float()


def quarter_turn(rgb: torch.Tensor, depth: torch.Tensor, mask: torch.Tensor, K: torch.Tensor,
                 T_ref_query: torch.Tensor
                 ) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Views (B, H, W[, 3]) turned a quarter (``torch.rot90``, k=1, to (B, W, H[, 3]): a pixel
    ``(u, v)`` goes to ``(v, W - 1 - u)``), as if the camera rolled about its viewing direction.

    Exact, no resampling: the rolled camera has
    :func:`~coordar.geometry.camera.rolled_intrinsics` and sees the same points turned by
    :data:`~coordar.geometry.camera.ROLL_90`, so ``T_ref_query' = T_ref_query @ ROLL_90^T``;
    the target ROC map of a query turns with its pixels, its values unchanged.
    """
    turn = (lambda x: torch.rot90(x, 1, dims=(1, 2)))
    back = torch.eye(4, dtype=T_ref_query.dtype, device=T_ref_query.device)
    back[:3, :3] = torch.from_numpy(ROLL_90.T).to(T_ref_query)  # the same for every view
    return (turn(rgb), turn(depth), turn(mask), rolled_intrinsics(K, rgb.shape[2]),
            T_ref_query @ back)


def roll_queries(raw: dict[str, torch.Tensor], turns: torch.Tensor) -> dict[str, torch.Tensor]:
    """``raw`` (a :class:`coordar.train.data.PairTensors` batch) with query ``i`` turned
    ``turns[i]`` (B,) quarter turns (:func:`quarter_turn`, 0-3)."""
    keys = ("qry_rgb", "qry_depth", "qry_mask", "qry_K", "T_ref_query")
    out = {**raw, **{key: raw[key].clone() for key in keys}}  # the caller's batch stays as is
    for k in range(1, 4):
        sel = torch.nonzero(turns.to(raw["qry_K"].device) >= k)[:, 0]
        if len(sel) == 0:
            break
        turned = quarter_turn(*(out[key][sel] for key in keys))
        for key, value in zip(keys, turned):
            out[key][sel] = value
    return out


def colour_jitter(rgb: torch.Tensor, cfg: AugmentConfig, gen: torch.Generator) -> torch.Tensor:
    """Per-sample brightness, contrast and saturation on (B, R, R, 3) float 0..255."""
    B = rgb.shape[0]
    dev = rgb.device
    on = _bernoulli(gen, B, cfg.p_colour_jitter).to(dev).view(B, 1, 1, 1)
    b = _uniform(gen, B, 1 - cfg.brightness, 1 + cfg.brightness).to(dev).view(B, 1, 1, 1)
    c = _uniform(gen, B, 1 - cfg.contrast, 1 + cfg.contrast).to(dev).view(B, 1, 1, 1)
    s = _uniform(gen, B, 1 - cfg.saturation, 1 + cfg.saturation).to(dev).view(B, 1, 1, 1)
    x = rgb * b
    mean = x.mean(dim=(1, 2, 3), keepdim=True)  # (B, 1, 1, 1)
    x = (x - mean) * c + mean
    grey = x.mean(dim=3, keepdim=True)  # (B, R, R, 1)
    x = (x - grey) * s + grey
    return torch.where(on, x, rgb).clamp(0, 255)


def replace_background(rgb: torch.Tensor, mask: torch.Tensor, raw_pool: torch.Tensor,
                       cfg: AugmentConfig, gen: torch.Generator) -> torch.Tensor:
    """Behind ``mask`` put another raw crop, colour noise, black, or keep the raw crop."""
    B, R = rgb.shape[:2]
    dev = rgb.device
    u = torch.rand(B, generator=gen).to(dev).view(B, 1, 1, 1)
    swap = torch.roll(raw_pool, shifts=1, dims=0).float()  # another pair's raw crop
    coarse = torch.rand(B, 3, 4, 4, generator=gen) * 200 + torch.rand(B, 3, 1, 1, generator=gen) * 55
    fine = torch.rand(B, 3, 32, 32, generator=gen) * 40 - 20
    noise = (F.interpolate(coarse.to(dev), size=(R, R), mode="bilinear", align_corners=False)
             + F.interpolate(fine.to(dev), size=(R, R), mode="nearest"))  # (B, 3, R, R)
    noise = noise.permute(0, 2, 3, 1)  # (B, R, R, 3)
    black = torch.zeros_like(rgb)
    p1, p2 = cfg.p_background_swap, cfg.p_background_swap + cfg.p_background_noise
    default = black if cfg.clean_background else rgb
    bg = torch.where(u < p1, swap, torch.where(u < p2, noise, default))
    return torch.where(mask.unsqueeze(-1), rgb, bg).clamp(0, 255)


def noisy_depth(depth: torch.Tensor, cfg: AugmentConfig, gen: torch.Generator) -> torch.Tensor:
    """Gaussian depth noise (sigma = a + b z) and random dropout (set to 0 = invalid)."""
    if cfg.depth_noise_m <= 0 and cfg.depth_noise_rel <= 0 and cfg.depth_dropout <= 0:
        return depth
    dev = depth.device
    sigma = cfg.depth_noise_m + cfg.depth_noise_rel * depth
    out = depth + sigma * torch.randn(depth.shape, generator=gen).to(dev)
    drop = torch.rand(depth.shape, generator=gen).to(dev) < cfg.depth_dropout
    return torch.where((depth > 0) & ~drop, out.clamp(min=1e-3), torch.zeros_like(depth))


def corrupt_patches(roc4: torch.Tensor, cfg: AugmentConfig, gen: torch.Generator) -> torch.Tensor:
    """Zero random rectangles (all 4 channels) of a (B, 4, R, R) map, per sample with
    probability ``p_ref_corruption``."""
    B, _, R, _ = roc4.shape
    dev = roc4.device
    keep = torch.ones(B, 1, R, R, device=dev)
    on = _bernoulli(gen, B, cfg.p_ref_corruption)
    ar = torch.arange(R, device=dev)
    for _ in range(cfg.ref_patches):
        side = (_uniform(gen, B, 0.05, cfg.ref_patch_frac) * R).long().clamp(min=1)  # (B,)
        y0 = (torch.rand(B, generator=gen) * (R - side)).long()
        x0 = (torch.rand(B, generator=gen) * (R - side)).long()
        ys = (ar[None] >= y0[:, None].to(dev)) & (ar[None] < (y0 + side)[:, None].to(dev))
        xs = (ar[None] >= x0[:, None].to(dev)) & (ar[None] < (x0 + side)[:, None].to(dev))
        box = (ys[:, :, None] & xs[:, None, :]) & on.to(dev).view(B, 1, 1)  # (B, R, R)
        keep = keep * (~box).unsqueeze(1).float()
    return roc4 * keep


def prepare_batch(raw: dict[str, torch.Tensor], cfg: AugmentConfig, gen: torch.Generator
                  ) -> tuple[NetworkInputs, torch.Tensor]:
    """Augment a raw batch (from :class:`coordar.train.data.PairTensors`) and build
    ``(inputs, target)`` with target ``X_Q`` (B, 4, R, R)."""
    B, R = raw["ref_rgb"].shape[:2]
    if cfg.p_roll > 0:
        on = _bernoulli(gen, B, cfg.p_roll)
        raw = roll_queries(raw, torch.where(on, torch.randint(1, 4, (B,), generator=gen), 0))
    views = {}
    for side in ("ref", "qry"):
        rgb, depth, mask, K = (raw[f"{side}_rgb"].float(), raw[f"{side}_depth"],
                               raw[f"{side}_mask"], raw[f"{side}_K"])
        raw_rgb = rgb
        if cfg.p_crop_jitter > 0:
            on = _bernoulli(gen, B, cfg.p_crop_jitter)
            scale = torch.where(on, _uniform(gen, B, 1 - cfg.crop_scale, 1 + cfg.crop_scale),
                                torch.ones(B))
            shift = torch.where(on[:, None], (torch.rand(B, 2, generator=gen) * 2 - 1)
                                * cfg.crop_shift * R, torch.zeros(B, 2))
            rgb, depth, mask, K = crop_jitter(rgb, depth, mask, K, scale, shift)
            raw_rgb = rgb
        rgb = replace_background(rgb, mask, raw_rgb, cfg, gen)
        if cfg.p_colour_jitter > 0:
            rgb = colour_jitter(rgb, cfg, gen)
        views[side] = (rgb, depth, mask, K)
    (r_rgb, r_depth, r_mask, r_K), (q_rgb, q_depth, q_mask, q_K) = views["ref"], views["qry"]
    inputs = make_inputs(r_rgb, noisy_depth(r_depth, cfg, gen), r_mask, r_K,
                         q_rgb, noisy_depth(q_depth, cfg, gen), q_mask, q_K)
    target = target_roc(q_depth, q_mask, q_K, raw["T_ref_query"], inputs.ref_frames)
    if cfg.p_ref_corruption > 0:
        inputs.ref_roc = corrupt_patches(inputs.ref_roc, cfg, gen)
    return inputs, target
