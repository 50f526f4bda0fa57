"""``coordar generate``: render a reference/query pair dataset with sim_scenes.

Example::

    coordar generate --objects train --pairs 100000 --seed 0 --out data/train --workers 2
    coordar generate --objects test --pairs 2000 --seed 1 --out data/test --rot-max 180
    coordar generate --objects train+procedural:train --pairs 100000 --seed 3 --out data/mix
    coordar generate --objects ~/meshes --mm --pairs 500 --seed 2 --out data/mine
    coordar generate --virtual-from data/train180 --pairs 6000 --seed 8 --out data/virt180

``--virtual-from`` makes a dataset of an existing one's pairs with each reference replaced by
the estimator's virtual view of it nearest the query (:mod:`coordar.data.virtual_pairs`).
"""

from __future__ import annotations

import argparse
import sys


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--objects",
                        help="'train', 'test' (fixed split of pybullet_data objects), "
                             "'procedural:train', 'procedural:test' (seeded procedural objects), "
                             "several joined by '+' (e.g. train+procedural:train) or a folder of "
                             "OBJ/STL/URDF meshes")
    parser.add_argument("--virtual-from", metavar="DIR",
                        help="instead of rendering, rebuild the first --pairs pairs of the pair "
                             "dataset DIR with virtual references")
    parser.add_argument("--virtual-angle", type=float, nargs=2, default=(60.0, 90.0),
                        metavar=("LOW", "HIGH"),
                        help="with --virtual-from: the turn of each virtual reference, drawn "
                             "uniformly between these degrees (the estimator turns by 75)")
    parser.add_argument("--pairs", type=int, required=True, help="number of pairs to write")
    parser.add_argument("--seed", type=int, default=0, help="dataset seed (output depends on it "
                        "alone)")
    parser.add_argument("--out", required=True, help="output folder")
    parser.add_argument("--workers", type=int, default=1, help="worker processes")
    parser.add_argument("--resume", action="store_true",
                        help="continue an existing dataset after its last complete shard")
    parser.add_argument("--shard-size", type=int, default=512,
                        help="pairs per shard (rounded up to a multiple of the group size)")
    parser.add_argument("--crop", type=int, default=128, help="crop size R in pixels")
    parser.add_argument("--rot-min", type=float, default=0.0,
                        help="min relative rotation between reference and query, degrees")
    parser.add_argument("--rot-max", type=float, default=90.0,
                        help="max relative rotation between reference and query, degrees")
    parser.add_argument("--noise", choices=("on", "off", "auto"), default="auto",
                        help="depth-sensor noise: on, off, or auto (= off for the training "
                             "objects train, procedural:train and their combination; on for the "
                             "others)")
    parser.add_argument("--occlusion-rate", type=float, default=0.3,
                        help="probability that a query view gets an occluder")
    parser.add_argument("--mm", action="store_true", help="external meshes are in millimetres")
    parser.add_argument("--scale", type=float, default=1.0,
                        help="extra scale factor for external meshes")


def run(args: argparse.Namespace) -> int:
    from coordar.data.pairs import ShardWriter
    from sim_scenes.objects import library, source_parts
    from sim_scenes.pairs import PairConfig, generate_pairs

    if args.pairs <= 0:
        print("error: --pairs must be positive", file=sys.stderr)
        return 2
    if args.virtual_from:
        return _run_virtual(args)
    if not args.objects:
        print("error: --objects (or --virtual-from) is required", file=sys.stderr)
        return 2
    from coordar_cli.commands._shared import load_library

    lib = load_library(args.objects, millimetres=args.mm, scale=args.scale)
    if lib is None:
        return 2
    objects = lib.objects
    distractors = objects if len(objects) >= 5 else objects + library("test").objects[:100]
    # clean depth for the training sets; train:uniform, like test, is for evaluation
    training = all(p in ("train", "procedural:train") for p in source_parts(args.objects))
    noise = args.noise == "on" or (args.noise == "auto" and not training)
    cfg = PairConfig(crop_px=args.crop, rot_deg=(args.rot_min, args.rot_max), noise=noise,
                     occlusion_rate=args.occlusion_rate)
    per = cfg.pairs_per_group
    shard_size = -(-args.shard_size // per) * per
    config = {"objects": args.objects if args.objects in ("train", "test") else lib.source,
              "millimetres": args.mm, "external_scale": args.scale, "pairs": args.pairs,
              "seed": args.seed, "shard_size": shard_size, "pair_config": cfg.to_json(),
              "workers": args.workers}
    writer = ShardWriter(args.out, config, [o.to_json() for o in objects], shard_size,
                         resume=args.resume)
    start = writer.num_pairs
    if start >= args.pairs:
        print(f"{args.out}: already complete ({start} pairs)")
        return 0
    _write(writer, generate_pairs(objects, distractors, cfg, args.seed, args.pairs, start,
                                  args.workers), args.pairs, "generate", args.out)
    return 0


def _write(writer, pairs, total: int, desc: str, out: str) -> None:
    """Every pair of ``pairs`` into ``writer`` under a progress bar, then the last shard."""
    from tqdm import tqdm

    with tqdm(total=total, initial=writer.num_pairs, unit="pair", desc=desc,
              smoothing=0.05) as bar:
        for pair in pairs:
            writer.add(pair)
            bar.update(1)
    writer.close()
    print(f"wrote {writer.num_pairs} pairs to {out}")


def _run_virtual(args: argparse.Namespace) -> int:
    from coordar.data.pairs import PairDataset, ShardWriter
    from coordar.data.virtual_pairs import virtual_pairs

    source = PairDataset(args.virtual_from)
    count = min(args.pairs, len(source))
    config = {"virtual_from": source.config, "pairs": count, "seed": args.seed,
              "virtual_angle_deg": list(args.virtual_angle), "shard_size": args.shard_size}
    writer = ShardWriter(args.out, config, list(source.objects.values()), args.shard_size,
                         resume=args.resume)
    start = writer.num_pairs
    if start >= count:
        print(f"{args.out}: already complete ({start} pairs)")
        return 0
    pairs = (p for _, p in virtual_pairs(source, args.seed, tuple(args.virtual_angle), start,
                                         count))
    _write(writer, pairs, count, "virtual references", args.out)
    return 0
