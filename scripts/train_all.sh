#!/usr/bin/env bash
# Reproduces the shipped checkpoint from scratch: render the training pairs, train the ROC
# tokenizer, train the estimator, export coordar/checkpoints/coordar_small. Every stage resumes
# (re-run the script after a crash or with a bigger budget). Budgets in minutes via env vars.
#   TOK_MIN=20 EST_MIN=100 PAIRS=12000 bash scripts/train_all.sh
# To fine-tune the shipped model when the scratch state is gone: INIT=coordar/checkpoints/coordar_small
set -euo pipefail
cd "$(dirname "$0")/.."
PAIRS=${PAIRS:-12000}
TOK_MIN=${TOK_MIN:-20}
EST_MIN=${EST_MIN:-100}
DATA=${DATA:-data/train}
RUNS=${RUNS:-runs}
C=.venv/bin/coordar
resume_flag() { [ -f "$1/state.json" ] && echo --resume || true; }

if [ -f "$DATA/manifest.json" ]; then
  $C generate --objects train --pairs "$PAIRS" --seed 1 --out "$DATA" --workers 2 --resume
else
  $C generate --objects train --pairs "$PAIRS" --seed 1 --out "$DATA" --workers 2
fi
if [ -z "${INIT:-}" ]; then
  $C train tokenizer --data "$DATA" --out "$RUNS/tokenizer" --minutes "$TOK_MIN" $(resume_flag "$RUNS/tokenizer")
  $C train estimator --data "$DATA" --tokenizer "$RUNS/tokenizer/model" --out "$RUNS/estimator" \
     --minutes "$EST_MIN" $(resume_flag "$RUNS/estimator")
else
  $C train estimator --data "$DATA" --init "$INIT" --out "$RUNS/estimator" --minutes "$EST_MIN" \
     $(resume_flag "$RUNS/estimator")
fi
echo "trained: $RUNS/estimator/model (copy to coordar/checkpoints/coordar_small.* once the benchmark says it is better)"
