"""Where ``estimate()`` spends its time: each pipeline stage's share, per preset.

Runs every preset (``coordar.estimator.PRESETS``) on the same query under ``cProfile`` and prints,
per stage, the mean milliseconds per call (the stages are the pipeline's functions; a stage's
time includes what it calls, so the consistency scores of the ICP gate count in both their rows;
the total also holds crops, the fused surface and bookkeeping). Profiling slows every call down a little;
``benchmarks/bench_latency.py`` gives the unprofiled totals.

    python benchmarks/profile_estimate.py [--refs 1] [--repeats 5] [--threads 2]
"""

from __future__ import annotations

import argparse
import cProfile
import pstats

import torch

#: (stage, function as ``file suffix:function name``) in pipeline order
STAGES = (
    ("virtual views (render)", "coordar/views/virtual.py", "virtual_references"),
    ("network", "coordar/nn/model.py", "predict_views"),
    ("robust fit (RANSAC)", "coordar/estimator.py", "solve"),
    ("gated ICP", "coordar/estimator.py", "_gated_icp"),
    ("symmetry flips (ICP)", "coordar/estimator.py", "_flips"),
    ("selector", "coordar/selection/__init__.py", "score"),
    ("consistency (ICP gate, confidence)", "coordar/selection/consistency.py", "fused_scores"),
    ("margin", "coordar/selection/margin.py", "selection_margin"),
    ("total", "coordar/estimator.py", "estimate"),
)


def stage_ms(stats: pstats.Stats, calls: int) -> dict[str, float]:
    """Cumulative ms per ``estimate`` call of each stage of :data:`STAGES`."""
    out = {}
    for name, path, func in STAGES:
        total = sum(v[3] for (f, _, fn), v in stats.stats.items()
                    if f.endswith(path) and fn == func)
        out[name] = 1e3 * total / calls
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--checkpoint", default=None, help="default: the shipped checkpoint")
    parser.add_argument("--refs", type=int, default=1, help="reference views (1 or more)")
    parser.add_argument("--repeats", type=int, default=5)
    parser.add_argument("--threads", type=int, default=2)
    args = parser.parse_args()
    torch.set_num_threads(args.threads)

    from bench_latency import duck_views  # the same query and references
    from coordar.estimator import PRESETS, PoseEstimator

    query, refs = duck_views(max(8, args.refs))
    refs = refs[:args.refs]
    net = PoseEstimator.from_pretrained(args.checkpoint).net
    table = {}
    for name, config in PRESETS.items():
        est = PoseEstimator(net, config)
        est.estimate(query, refs)  # warm-up
        profiler = cProfile.Profile()
        profiler.enable()
        for _ in range(args.repeats):
            est.estimate(query, refs)
        profiler.disable()
        table[name] = stage_ms(pstats.Stats(profiler), args.repeats)
    print(f"ms per estimate() under cProfile, {args.refs} reference(s), {args.threads} threads, "
          f"mean of {args.repeats}")
    print(f"{'stage':36s}" + "".join(f"{n:>10s}" for n in table))
    for stage, _, _ in STAGES:
        print(f"{stage:36s}" + "".join(f"{table[n][stage]:10.0f}" for n in table))


if __name__ == "__main__":
    main()
