"""Benchmark pair generation: pairs and rendered views per second, bytes per pair on disk.

    .venv/bin/python benchmarks/bench_generate.py --pairs 400 --workers 2
    .venv/bin/python benchmarks/bench_generate.py --objects test --rot-max 180 --noise on

Targets: >= 20 pairs/s with 2 workers on the 2-core machine at 128 px crops, and
<= 100 KB per pair. Also prints how the relative rotations and visible fractions came out.
"""

from __future__ import annotations

import argparse
import os
import shutil
import sys
import tempfile
import time

import numpy as np

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--objects", default="train")
    ap.add_argument("--pairs", type=int, default=400)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--rot-max", type=float, default=90.0)
    ap.add_argument("--noise", choices=["on", "off"], default="off")
    ap.add_argument("--crop", type=int, default=128)
    ap.add_argument("--keep", help="write the dataset here instead of a temporary folder")
    args = ap.parse_args()

    from coordar.data.pairs import PairDataset, ShardWriter
    from sim_scenes.objects import library
    from sim_scenes.pairs import PairConfig, generate_pairs

    t0 = time.perf_counter()
    lib = library(args.objects)
    t_lib = time.perf_counter() - t0
    cfg = PairConfig(crop_px=args.crop, rot_deg=(0.0, args.rot_max), noise=args.noise == "on")
    out = args.keep or tempfile.mkdtemp(prefix="bench_generate_")
    try:
        writer = ShardWriter(out, {"bench": True}, [o.to_json() for o in lib.objects], 256,
                             resume=False)
        # warm-up of the worker pool is part of the measured time (as in real use)
        t0 = time.perf_counter()
        n = 0
        for pair in generate_pairs(lib.objects, lib.objects, cfg, args.seed, args.pairs, 0,
                                   args.workers):
            writer.add(pair)
            n += 1
        writer.close()
        elapsed = time.perf_counter() - t0
        ds = PairDataset(out)
        size = sum(os.path.getsize(os.path.join(out, s["file"])) for s in ds.shards)
        a = ds.arrays(keys=("rot_deg", "visib_fract"))
        print(f"objects {args.objects}: {len(lib)} (library load {t_lib:.1f} s)")
        print(f"{n} pairs in {elapsed:.1f} s with {args.workers} workers: "
              f"{n / elapsed:.1f} pairs/s, {2 * n / elapsed:.1f} crop views/s "
              f"(crop {args.crop} px, noise {args.noise})")
        print(f"{size / n / 1024:.1f} KB per pair on disk ({size / 2**20:.1f} MiB total)")
        rot, vis = a["rot_deg"], a["visib_fract"]
        edges = [0, 30, 60, 90, 120, 150, 180]
        hist = np.histogram(rot, bins=edges)[0]
        print("rot_deg bins " + ", ".join(f"{lo}-{hi}: {c}" for lo, hi, c in
                                         zip(edges[:-1], edges[1:], hist)))
        print(f"visib_fract: median {np.median(vis):.2f}, < 0.9: {(vis < 0.9).mean():.0%}, "
              f"< 0.6: {(vis < 0.6).mean():.0%}")
    finally:
        if not args.keep:
            shutil.rmtree(out, ignore_errors=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
