#!/usr/bin/env bash
# Re-measures every figure of the README's Results section, with the shipped checkpoint (or
# CKPT=path/to/checkpoint for the benchmark and latency). Pick the parts with WHAT.
#   bash scripts/measure_all.sh                      # all: bench latency trials track demo
#   WHAT="bench" CKPT=runs/estimator2/model OUT=bench_out/v2 bash scripts/measure_all.sh
# About 45 minutes on 2 cores (estimated); the bench's rendered cases are cached in OUT/cases.
set -euo pipefail
cd "$(dirname "$0")/.."
WHAT=${WHAT:-"bench latency trials track demo"}
OUT=${OUT:-bench_out/main}
C=.venv/bin/coordar
ckpt_flag=${CKPT:+--checkpoint $CKPT}
for part in $WHAT; do
  echo "== $part"
  case $part in
    bench) $C bench --objects test --pairs 100 --refs 8 --seed 0 \
             --methods coordar,coordar+icp,coordar+views,coordar+flips,o3d,tokenizer-oracle,gt-roc \
             --steps 1 $ckpt_flag --out "$OUT" ;;
    steps) $C bench --objects test --pairs 40 --refs 1 --seed 0 --methods coordar --steps 1,4,16 \
             $ckpt_flag --out "$OUT-steps" ;;
    latency) .venv/bin/python benchmarks/bench_latency.py $ckpt_flag ;;
    trials) .venv/bin/graspkit trials --objects test --trials 30 --pose-source gt,coordar,o3d \
              --refs 8 --seed 0 --out out/trials ;;
    track) $C track --frames 30 --seed 0 $ckpt_flag --out out/track ;;
    demo) $C demo --out out/demo $ckpt_flag ;;
    *) echo "unknown part $part" >&2; exit 2 ;;
  esac
done
