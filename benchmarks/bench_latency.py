"""Latency of the estimator on this machine: one query, no file I/O.

Prints the median over repeats of: the network at 1, 4 and 16 generation steps (batch 1), the
robust fit alone (RANSAC-Umeyama on the predicted ROC map), and whole ``estimate`` calls of
each preset (``coordar.estimator.PRESETS``) with one reference and with eight, given as views and
as a ``ReferenceSet`` kept between the calls (a loop over queries of the same object).

    python benchmarks/bench_latency.py [--checkpoint PATH] [--threads 2] [--repeats 20] \
        [--json docs/results/06_latency.json]

``--json`` also writes the figures as a results table (``"kind": "table"``, the schema of
``coordar/bench/tables.py``) for ``scripts/results_tables.py``.
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import torch


def median_ms(fn, repeats: int) -> float:
    fn()  # warm-up
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append((time.perf_counter() - t) * 1e3)
    return float(np.median(times))


def duck_views(k: int = 8):
    """The benchmark's query (a 640x480 view of the held-out duck on a table) and ``k``
    reference views of it from the registration station."""
    from sim_scenes import build_scene, camera_intrinsics, library, orbit_pose
    from sim_scenes.station import capture_references

    record = next(r for r in library("test").objects if r.name == "duck")
    refs = capture_references(record, k=k, seed=0)
    scene = build_scene(record, seed=1)
    K = camera_intrinsics(640, 480, 45.0)
    query = scene.view(orbit_pose(scene.target_center(), 0.45, 0.7, 0.8), K, 640, 480)
    scene.close()
    return query, refs


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    parser.add_argument("--threads", type=int, default=2)
    parser.add_argument("--repeats", type=int, default=20)
    parser.add_argument("--json", default=None, help="also write the table here")
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from coordar.checkpoint import checkpoint_paths
    from coordar.estimator import PRESETS, SHIPPED_CHECKPOINT, PoseEstimator
    from coordar.references import ReferenceSet

    query, refs = duck_views(8)
    ref = refs[0]

    est = PoseEstimator.from_pretrained(args.checkpoint)
    weights = checkpoint_paths(args.checkpoint or SHIPPED_CHECKPOINT)[0]
    print(f"checkpoint {weights} ({weights.stat().st_size / 1e6:.1f} MB), "
          f"{args.threads} threads, median of {args.repeats}")
    q, r = est.crop(query), est.crop(ref)
    table = []
    for steps in (1, 4, 16):
        ms = median_ms(lambda: est.net.predict_views([r], [q], steps=steps), args.repeats)
        table.append((f"network, {steps} step{'s' if steps > 1 else ''}", ms))
        print(f"network, {steps:2d} step(s): {ms:7.1f} ms")
    pred = est.predict(query, [ref])[0]
    rows = [("robust fit (RANSAC) alone",
             lambda: est.solve(pred, ref))]
    for name, config in PRESETS.items():
        preset = PoseEstimator(est.net, config)
        rows += [(f"estimate(), {name}, 1 reference", lambda e=preset: e.estimate(query, ref)),
                 (f"estimate(), {name}, 8 references", lambda e=preset: e.estimate(query, refs))]
        if name != "thorough":
            # a loop over queries with the same references: their own work is made once
            one, eight = ReferenceSet(ref), ReferenceSet(refs)
            rows += [(f"estimate(), {name}, 1 reference, a ReferenceSet",
                      lambda e=preset, s=one: e.estimate(query, s)),
                     (f"estimate(), {name}, 8 references, a ReferenceSet",
                      lambda e=preset, s=eight: e.estimate(query, s))]
    for name, fn in rows:
        ms = median_ms(fn, args.repeats)
        table.append((name, ms))
        print(f"{name + ':':52s} {ms:7.1f} ms")
    if args.json:
        import json
        import subprocess

        commit = subprocess.run(["git", "rev-parse", "--short", "HEAD"], capture_output=True,
                                text=True).stdout.strip() or "unknown"
        data = {"kind": "table", "title": "Latency",
                "command": "python benchmarks/bench_latency.py",
                "note": (f"Median of {args.repeats}, {args.threads} threads, a 640x480 query of "
                         f"the duck, one run at commit {commit} on an otherwise idle machine (runs "
                         "move by up to a third); `benchmarks/profile_estimate.py` shows where "
                         "each preset spends its time."),
                "columns": ["what", "ms"],
                "rows": [[name, f"{ms:.0f}" if ms >= 100 else f"{ms:.1f}"] for name, ms in table]}
        with open(args.json, "w") as f:
            f.write(json.dumps(data, indent=1) + "\n")
        print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
