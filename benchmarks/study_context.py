"""Does the token decoder use the tokens it is given? Masked-token accuracy against the fraction
of true tokens shown, on held-out pairs.

    python benchmarks/study_context.py --checkpoint coordar/checkpoints/coordar_small \
        --data ~/coordar-runs/data/train180 --rot-max-deg 90 --json OUT.json

Multi-step generation helps only if a pass conditioned on the tokens already committed predicts
the rest better than the first pass did. This measures the best case of that: the true tokens
at a random ``visible`` fraction of the positions (teacher forcing, which is what training
shows), and the accuracy and mean probability of the true token on the other positions, per
pair and rotation bin. The training mask ratio is drawn from [mask_ratio_min, 1] (0.7 by
default), so ``visible`` above 0.3 is outside what the network was trained on.

The pairs are the training run's held-out split of ``--data`` (``split_indices(n, 256, 0)``,
within ``--rot-max-deg``), never the test split.
"""

from __future__ import annotations

import argparse
import json
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

import torch  # noqa: E402

from coordar.nn.model import CoordARNet  # noqa: E402
from coordar.train.augment import prepare_batch  # noqa: E402
from coordar.train.config import AugmentConfig  # noqa: E402
from coordar.train.data import (  # noqa: E402
    PairTensors, load_pair_arrays, rotation_deg, split_indices, within_rotation,
)

VISIBLE = (0.0, 0.1, 0.2, 0.3, 0.5, 0.7, 0.9)


#: What the shown tokens are: the truth at random positions; the truth at the positions the first
#: pass is most confident about; the first pass's own tokens there (what 2-step confidence-order
#: generation commits).
SHOWN = ("true-random", "true-confident", "own-confident")


@torch.no_grad()
def context_accuracy(net: CoordARNet, pairs: PairTensors, indices: torch.Tensor,
                     visible: tuple[float, ...] = VISIBLE, shown: str = "true-random",
                     batch_size: int = 32, seed: int = 0) -> dict[float, dict[str, float]]:
    """``{visible: {"acc", "acc_first", "p_true"}}``: accuracy and mean probability of the true
    token on the hidden positions, with a ``visible`` fraction of the positions shown
    (``shown``, one of :data:`SHOWN`; random positions from ``seed``); ``acc_first`` is the first
    pass's accuracy (nothing shown) on the same hidden positions, so ``acc - acc_first`` is what
    the shown tokens gained."""
    net.eval()
    gen = torch.Generator().manual_seed(seed)
    T = net.config.num_tokens
    sums = {v: [0.0, 0.0, 0, 0.0] for v in visible}
    for i in range(0, len(indices), batch_size):
        idx = indices[i:i + batch_size]
        inputs, target = prepare_batch(pairs.batch(idx, torch.device("cpu")),
                                       AugmentConfig.none(), gen)
        ids = net.tokenizer.tokenize(target)  # (B, T)
        cond = net.encode(inputs.ref_rgb, inputs.ref_roc, inputs.qry_rgb, inputs.qry_geo)
        everything = torch.ones_like(ids, dtype=torch.bool)
        first = net.decoder(ids, everything, cond, net.tokenizer.codebook).float()  # (B, T, K)
        conf, own = first.softmax(-1).max(-1)  # (B, T) each
        for v in visible:
            n_shown = int(round(v * T))
            key = torch.rand(len(idx), T, generator=gen) if shown == "true-random" else -conf
            masked = key.argsort(1).argsort(1) >= n_shown  # (B, T)
            given = own if shown == "own-confident" else ids
            logits = net.decoder(given, masked, cond, net.tokenizer.codebook).float()
            p = logits.softmax(-1)
            hit = (logits.argmax(-1) == ids) & masked
            p_true = p.gather(-1, ids[..., None]).squeeze(-1) * masked
            s = sums[v]
            s[0] += float(hit.sum())
            s[1] += float(p_true.sum())
            s[2] += int(masked.sum())
            s[3] += float(((own == ids) & masked).sum())
    return {v: {"acc": s[0] / max(s[2], 1), "acc_first": s[3] / max(s[2], 1),
                "p_true": s[1] / max(s[2], 1)}
            for v, s in sums.items()}


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--checkpoint", action="append", required=True,
                   help="estimator checkpoint(s) to compare")
    p.add_argument("--data", nargs="+", required=True, help="pair dataset folder(s)")
    p.add_argument("--rot-max-deg", type=float, default=90.0)
    p.add_argument("--val-count", type=int, default=256)
    p.add_argument("--json", default="")
    args = p.parse_args(argv)
    torch.set_num_threads(int(os.environ.get("OMP_NUM_THREADS", "1")))
    pairs = PairTensors(load_pair_arrays(args.data if len(args.data) > 1 else args.data[0]))
    _, val = split_indices(len(pairs), args.val_count, seed=0)
    val = within_rotation(pairs, val, args.rot_max_deg)
    rot = rotation_deg(pairs.tensors["T_ref_query"][val])
    bins = [(0, 30), (30, 60), (60, 90), (90, 180)]
    out = {}
    for ck in args.checkpoint:
        net = CoordARNet.from_checkpoint(ck).float()
        res = {}
        print(ck)
        print("  accuracy on the hidden tokens, and its gain over the first pass on them")
        print("  shown           bin      n  " + "  ".join(f"vis {v:.1f}  " for v in VISIBLE))
        for mode in SHOWN:
            for lo, hi in bins:
                sel = val[(rot > lo) & (rot <= hi)] if lo else val[rot <= hi]
                if not len(sel):
                    continue
                r = {"n": len(sel), **{str(v): a for v, a in
                                       context_accuracy(net, pairs, sel, shown=mode).items()}}
                res[f"{mode} {lo}-{hi}"] = r
                print(f"  {mode:15s} {lo:>3d}-{hi:<4d} {r['n']:3d}  "
                      + "  ".join(f"{r[str(v)]['acc']:.2f}{r[str(v)]['acc'] - r[str(v)]['acc_first']:+.2f}"
                                  for v in VISIBLE), flush=True)
        out[ck] = res
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
