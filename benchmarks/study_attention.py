"""Does the fusion's cross-attention find the reference patch that each query patch shows?

The paper's fusion reads the reference's coordinates (values) where the reference looks like the
query (affinity of query and reference RGB features): a query token should attend to the
reference token showing the same surface. On pairs of a rendered dataset within ``--max-rot-deg``
(as rendered, no augmentation), for each query token that shows surface the reference saw
(:func:`coordar.train.estimator.correspondence_targets`), per fusion block and rotation bin:

- ``argmax right``: the share whose most-attended reference token (the heads' mean) is the
  corresponding one;
- ``mass``: the mean attention on it (uniform attention would give 1/64 = 0.016);
- ``same position``: the share whose corresponding token sits at the query token's own grid
  position, what a matcher by position alone would get right;
- ``pose``: the share of pairs whose pose from the block's argmax matches alone is right: each
  query token's mean point (from its depth) paired with the mean coordinates of the reference
  token it attends to most, fitted by the trimmed Kabsch of the training-time pose proxy
  (:func:`coordar.train.estimator.pose_proxy_success`, ADD < 0.1 d on the query's points).

Per bin it also gives the pose proxy of the network's own prediction (1-step argmax, the
``decoder`` row) and of the true correspondences (``true matches``: the same fit on the
corresponding tokens), what a perfect matcher of the surface both views saw would give.

    python benchmarks/study_attention.py DATA --checkpoint shipped --checkpoint RUN/model \\
        --pairs 192

``--max-rot-deg 180`` on a 0-180 degree dataset adds the bins beyond 90 degrees.
"""

from __future__ import annotations

import argparse

import numpy as np
import torch

from coordar.estimator import SHIPPED_CHECKPOINT
from coordar.nn.inputs import xyz_map
from coordar.nn.model import CoordARNet
from coordar.train.augment import prepare_batch
from coordar.train.config import AugmentConfig
from coordar.train.data import PairTensors, load_pair_arrays, rotation_deg, within_rotation
from coordar.train.estimator import correspondence_targets, pose_proxy_success, token_means

BINS = ((0, 30), (30, 60), (60, 90), (90, 120), (120, 150), (150, 180))
DECODER, TRUE = -1, -2  # block column values of the per-pair pose rows


@torch.no_grad()
def attention_rows(net: CoordARNet, pairs: PairTensors, indices: torch.Tensor,
                   batch_size: int = 32) -> np.ndarray:
    """(rows, 6): block, rotation (degrees), argmax right, mass, same position, pose right; the
    first three a mean over the pair's corresponding query tokens (pairs without any are left
    out). Two more rows a pair, block ``DECODER`` and ``TRUE``, hold only the pose of the
    network's prediction and of the true matches (NaN elsewhere)."""
    probs: list[torch.Tensor] = []
    hooks = [blk.cross_attn.register_forward_hook(
        lambda m, args, out: probs.append(m.probabilities(args[0], args[1]).mean(1)))
        for blk in net.fusion.blocks]
    gen = torch.Generator().manual_seed(0)
    patch = net.config.tokenizer.downsample
    rows = []
    try:
        for i in range(0, len(indices), batch_size):
            raw = pairs.batch(indices[i:i + batch_size], "cpu")
            inputs, target = prepare_batch(raw, AugmentConfig.none(), gen)
            probs.clear()
            pred = net.predict_from_inputs(inputs, steps=1, order="raster")
            index, used = correspondence_targets(inputs.ref_roc, target, patch)  # (B, T) each
            rot = rotation_deg(raw["T_ref_query"])  # (B,)
            same = index == torch.arange(index.shape[1])  # (B, T)
            qry_xyz = xyz_map(raw["qry_depth"], raw["qry_K"])  # (B, R, R, 3) query metres
            seen = raw["qry_mask"].bool() & (raw["qry_depth"] > 0)  # (B, R, R)
            qry_mean, qry_cover = token_means(
                torch.cat([qry_xyz.permute(0, 3, 1, 2), seen[:, None].float()], 1), patch)
            ref_mean, ref_cover = token_means(inputs.ref_roc, patch)  # (B, T, 3) in S
            ref_mean = inputs.ref_frames.from_roc(ref_mean)  # (B, T, 3) reference metres
            pred_ref = inputs.ref_frames.from_roc(pred.roc)  # (B, R, R, 3)
            T = raw["T_ref_query"].double().numpy()
            d = inputs.ref_frames.diameter.double().numpy()

            def pose_ok(b: int, ref_pts: torch.Tensor, qry_pts: torch.Tensor) -> float:
                return float(pose_proxy_success(ref_pts.double().numpy(),
                                                qry_pts.double().numpy(), T[b], d[b]))

            for b in range(len(rot)):
                on = pred.mask[b] & seen[b]
                nan = (np.nan,) * 3
                rows.append((DECODER, float(rot[b]), *nan,
                             pose_ok(b, pred_ref[b][on], qry_xyz[b][on])))
                u = used[b] & (qry_cover[b] >= 0.3)
                rows.append((TRUE, float(rot[b]), *nan,
                             pose_ok(b, ref_mean[b][index[b]][u], qry_mean[b][u])))
            for k, p in enumerate(probs):  # (B, Tq, Tr) the heads' mean
                right = p.argmax(-1) == index
                mass = p.gather(2, index[..., None])[..., 0]
                # the pose matcher attends among the reference tokens that show the object
                best = p.masked_fill(ref_cover[:, None, :] < 0.3, -1.0).argmax(-1)  # (B, Tq)
                for b in range(len(rot)):
                    u = used[b]
                    if u.any():
                        q = qry_cover[b] >= 0.3
                        rows.append((k, float(rot[b]), float(right[b][u].float().mean()),
                                     float(mass[b][u].mean()), float(same[b][u].float().mean()),
                                     pose_ok(b, ref_mean[b][best[b]][q], qry_mean[b][q])))
    finally:
        for h in hooks:
            h.remove()
    return np.array(rows)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("data", help="a rendered pair dataset (coordar generate)")
    p.add_argument("--checkpoint", action="append", default=None,
                   help="'shipped' or a checkpoint; repeat to compare (default shipped)")
    p.add_argument("--pairs", type=int, default=192, help="pairs drawn within the angle")
    p.add_argument("--max-rot-deg", type=float, default=90.0)
    p.add_argument("--seed", type=int, default=1)
    p.add_argument("--threads", type=int, default=1)
    args = p.parse_args(argv)
    torch.set_num_threads(args.threads)
    pairs = PairTensors(load_pair_arrays(args.data))
    idx = within_rotation(pairs, torch.arange(len(pairs)), args.max_rot_deg)
    pick = torch.randperm(len(idx), generator=torch.Generator().manual_seed(args.seed))
    idx = idx[pick[:args.pairs]].sort().values
    for ck in args.checkpoint or ["shipped"]:
        net = CoordARNet.from_checkpoint(SHIPPED_CHECKPOINT if ck == "shipped" else ck)
        rows = attention_rows(net, pairs, idx)
        print(f"{ck}: {len(idx)} pairs of {args.data}")
        print("block | rotation | pairs | argmax right | mass | same position | pose")
        for k in range(len(net.fusion.blocks)):
            for lo, hi in BINS:
                r = rows[(rows[:, 0] == k) & (rows[:, 1] >= lo) & (rows[:, 1] < hi)]
                if len(r):
                    print(f"{k} | {lo}-{hi} | {len(r)} | {r[:, 2].mean():.3f} | "
                          f"{r[:, 3].mean():.3f} | {r[:, 4].mean():.3f} | {r[:, 5].mean():.2f}")
        for name, k in (("decoder", DECODER), ("true matches", TRUE)):
            for lo, hi in BINS:
                r = rows[(rows[:, 0] == k) & (rows[:, 1] >= lo) & (rows[:, 1] < hi)]
                if len(r):
                    print(f"{name} | {lo}-{hi} | {len(r)} | | | | {r[:, 5].mean():.2f}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
