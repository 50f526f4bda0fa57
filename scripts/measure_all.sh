#!/usr/bin/env bash
# Re-measures every figure of docs/results.md, with the shipped checkpoint (or
# CKPT=path/to/checkpoint for the benchmark, latency and onboarding). Pick the parts with WHAT.
#   bash scripts/measure_all.sh                      # all: bench resting-poses seed1 procedural latency trials onboarding track calibration demo
#   WHAT="bench" CKPT=runs/estimator2/model OUT=bench_out/v2 bash scripts/measure_all.sh
#   WHAT=dev bash scripts/measure_all.sh             # the three development sets (tuning only)
# About 100 minutes on 2 cores (measured part by part: the first bench and latency 25, the other
# benches 10-18 each, the six trial runs 14, calibration 15, onboarding 6); the bench's rendered
# cases are cached in OUT/cases. Only the first bench and latency need the machine otherwise idle.
# The figures of docs/results.md are rendered from docs/results/NN_*.json by scripts/results_tables.py.
set -euo pipefail
cd "$(dirname "$0")/.."
WHAT=${WHAT:-"bench resting-poses seed1 procedural latency trials onboarding track calibration demo"}
OUT=${OUT:-bench_out/main}
C=.venv/bin/coordar
ckpt_flag=${CKPT:+--checkpoint $CKPT}
for part in $WHAT; do
  echo "== $part"
  case $part in
    bench) $C bench --objects test --pairs 100 --refs 8 --seed 0 \
             --methods coordar,fast,default,thorough,o3d,tokenizer-oracle,gt-roc \
             --steps 1 $ckpt_flag --out "$OUT" ;;
    resting-poses) $C bench --objects test --pairs 100 --refs 8 --resting-poses 2 --seed 0 \
               --methods default,o3d $ckpt_flag --out "$OUT-two-resting-poses" ;;
    seed1) $C bench --objects test --pairs 100 --refs 8 --seed 1 \
             --methods default,o3d $ckpt_flag --out "$OUT-seed1" ;;
    procedural) $C bench --objects procedural:test --pairs 100 --refs 8 --seed 0 \
             --methods coordar,default,o3d --steps 1 $ckpt_flag --out bench_out/procedural-test ;;
    steps) $C bench --objects test --pairs 40 --refs 1 --seed 0 --methods coordar --steps 1,4,16 \
             $ckpt_flag --out "$OUT-steps" ;;
    latency) .venv/bin/python benchmarks/bench_latency.py $ckpt_flag ;;
    trials) runs=()  # one run per task and pose source, each well under 10 minutes
            for task in pick reorient; do
              for src in gt coordar o3d; do
                .venv/bin/graspkit trials --objects test --trials 50 --pose-source $src \
                  --task $task --seed 0 --out "out/trials_${task}_$src"
                runs+=("out/trials_${task}_$src/results.json")
              done
            done
            .venv/bin/python scripts/results_tables.py --trials-from "${runs[@]}" ;;
    onboarding) .venv/bin/python benchmarks/bench_onboarding.py --objects test --num-objects 20 \
                  --queries 4 --seed 0 --resting-poses 2 $ckpt_flag --records out/onboarding.jsonl \
                  --json out/onboarding.json ;;
    calibration)  # development sets only: the look-again thresholds of coordar.types
            $C bench --objects train --dev --pairs 100 --refs 8 --seed 11 --methods default \
              $ckpt_flag --out bench_out/calib-train
            $C bench --objects procedural:train --dev --pairs 100 --refs 8 --seed 12 \
              --methods default $ckpt_flag --out bench_out/calib-procedural
            .venv/bin/python scripts/calibrate_confidence.py bench_out/calib-train \
              bench_out/calib-procedural --method default --precision 0.95 --bound \
              --png out/reliability.png --json out/07_calibration.json ;;
    track) $C track --frames 30 --seed 0 $ckpt_flag --out out/track ;;
    demo) $C demo --out out/demo $ckpt_flag ;;
    dev) for spec in "train 60 1" "train 120 2" "train:uniform 80 3"; do
           set -- $spec
           d=bench_out/dev-${1/:/-}-seed$3
           $C bench --objects "$1" --dev --pairs "$2" --refs 8 --seed "$3" --methods o3d --out "$d"
           .venv/bin/python benchmarks/study_settings.py "$d"/cases/* --refs 8 \
             --config symmetry_flips=True $ckpt_flag
         done ;;
    *) echo "unknown part $part" >&2; exit 2 ;;
  esac
done
