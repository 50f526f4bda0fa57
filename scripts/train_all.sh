#!/usr/bin/env bash
# Reproduces the shipped checkpoint from scratch (stages 1, 3, campaign and finetune, the default), or tries
# stage 2 (measured and not shipped: see docs/experiments.md). Every stage resumes (re-run the
# script after a crash, or to continue the campaign's plan). Budgets in minutes via env vars.
#   Stage 1: render 0-90 degree training pairs, train the ROC tokenizer, train the estimator.
#   Stage 2: render 0-180 degree pairs with the depth-sensor noise model and fine-tune the
#            estimator from stage 1 on both sets (TOK2=1 fine-tunes the tokenizer first).
#   Stage 3: fine-tune the tokenizer's decoder alone on both sets (encoder and codebook frozen,
#            so the estimator's token ids stay valid); writes RUNS/tokenizer3/estimator, where
#            the campaign starts.
#   Stage 4: the paper's "w/o tokenization" ablation (measured, not shipped): a continuous
#            regression head on the stage-2 encoders (fresh decoder), both sets, 100 minutes;
#            writes RUNS/reg/model. Bench it with `coordar bench --checkpoint RUNS/reg/model`.
#   Campaign: the long fine-tune of stage 3's estimator (or, when stage 3 is not in STAGES, of
#            INIT, by default the shipped checkpoint) on broad data: pairs with depth
#            noise of the train split (0-180 degrees, and DATA3 within 90) and of the procedural
#            train families (0-180), of which it trains on those within ROT_MAX degrees
#            (default 90: 0-180 at once undoes the network's small-rotation skill, and 135
#            at peak lr 4e-5 cost as much; docs/experiments.md),
#            half the batches with every token masked (FULL_MASK, the one-step sampler's
#            condition), FUSION_DEPTH fusion blocks (0: INIT's; more: the added ones start
#            as identities), AUGMENT (default | none: the augmentation preset), ROLL (the
#            share of queries rolled by quarter turns about the viewing direction), ATTN (the
#            weight of the loss teaching the fusion's cross-attention the reference patch
#            each query patch shows; 0: off), with
#            MORE=1 two more sources within 90 degrees (DATA4: the train split, DATA5: the
#            procedural train families, 12,000 pairs each, new seeds),
#            VIRTUAL=1 (the default) also 6,000 pairs of each of the
#            first two sources rebuilt with the estimator's
#            virtual references (DATAV, DATAVP: what the one-reference estimator feeds the
#            network, which rendered pairs never show it; `coordar generate --virtual-from`),
#            one cosine schedule over
#            PLAN_MIN minutes (480) from a peak lr of CAMPAIGN_LR (4e-5),
#            spread across as many resumed runs as it takes (CAMPAIGN_MIN each;
#            SIGTERM stops a run cleanly), snapshots every 15 minutes for
#            scripts/learning_curve.py. Keep RUNS and the data outside the work tree:
#   RUNS=~/coordar-runs DATA2=~/coordar-runs/data/train180 DATAP=~/coordar-runs/data/proc180 \
#     DATA3=~/coordar-runs/data/train90n DATAV=~/coordar-runs/data/virt180 \
#     DATAVP=~/coordar-runs/data/virtp180 CAMPAIGN_MIN=120 STAGES=campaign bash scripts/train_all.sh
#   TOK_MIN=20 EST_MIN=100 DEC_MIN=25 PAIRS=12000 STAGES="1 3" bash scripts/train_all.sh   # stages 1 and 3
#   Finetune: the short fine-tune that made the shipped checkpoint from the campaign's result
#            (or, when campaign is not in STAGES, from INIT, by default the shipped checkpoint):
#            all seven sources (the campaign's five rendered ones and its two virtual ones),
#            pairs within 90 degrees, every token masked, the attention loss at 0.5, one
#            cosine over FT_PLAN_MIN minutes (100) from a peak lr of 1e-4 after 200 warm-up
#            steps, in runs of FT_MIN minutes (100) that resume one another, snapshots every 15
#            minutes; the mean of the snapshots from 60 % of the plan on, and the last model,
#            is written to RUNS/finetune/averaged (scripts/average_snapshots.py).
#   Ablation: the paper's ablation table at one shared budget: each arm a fresh network
#            around the shipped tokenizer (so every token arm predicts the same token ids),
#            trained ABL_STEPS steps (1500) from scratch on the campaign's pairs within ROT_MAX,
#            one cosine over those steps each, into RUNS/ablation/<arm>: tokens (masked AR,
#            the shipped design), parallel (every token masked in training: one-shot
#            prediction), regression (w/o tokenization), rgb-only (the paper's RGB-only query).
#            A budget in steps, not minutes, so that arms trained on different machines or
#            beside other work get the same training. ABL_ARMS picks some (two processes at
#            one thread each train two at once); ABL_RUN_MIN caps one run's minutes (600;
#            resumed later); benchmarks/bench_ablation.py benches them side by side.
# To fine-tune the shipped model when the scratch state is gone (fresh machine), run a stage
# alone from it (INIT, by default the shipped checkpoint): STAGES=finetune bash scripts/train_all.sh
set -euo pipefail
cd "$(dirname "$0")/.."
PAIRS=${PAIRS:-12000}
TOK_MIN=${TOK_MIN:-20}
EST_MIN=${EST_MIN:-100}
TOK2_MIN=${TOK2_MIN:-20}
EST2_MIN=${EST2_MIN:-85}
DEC_MIN=${DEC_MIN:-25}
REG_MIN=${REG_MIN:-100}
CAMPAIGN_MIN=${CAMPAIGN_MIN:-120}
PLAN_MIN=${PLAN_MIN:-480}
CAMPAIGN_LR=${CAMPAIGN_LR:-4e-5}
ROT_MAX=${ROT_MAX:-90}
FULL_MASK=${FULL_MASK:-0.5}
AUGMENT=${AUGMENT:-default}
ROLL=${ROLL:-0}
ATTN=${ATTN:-0}
FUSION_DEPTH=${FUSION_DEPTH:-0}
DATAP=${DATAP:-data/proc180}
DATA3=${DATA3:-data/train90n}
DATA4=${DATA4:-data/train90s20}
DATA5=${DATA5:-data/proc90s21}
MORE=${MORE:-0}
DATAV=${DATAV:-data/virt180}
DATAVP=${DATAVP:-data/virtp180}
VIRTUAL=${VIRTUAL:-1}
STAGES=${STAGES:-1 3 campaign finetune}
DATA=${DATA:-data/train}
DATA2=${DATA2:-data/train180}
RUNS=${RUNS:-runs}
C=.venv/bin/coordar
resume_flag() { [ -f "$1/state.json" ] && echo --resume || true; }
steps_done() {  # run-folder: the training steps its state has (0 before the first run)
  .venv/bin/python -c 'import json, sys, pathlib
f = pathlib.Path(sys.argv[1]) / "state.json"
print(json.loads(f.read_text())["meta"]["step"] if f.exists() else 0)' "$1"
}
generate() {  # out seed extra-flags... (OBJECTS=... picks another source)
  local out=$1 seed=$2; shift 2
  local objects=${OBJECTS:-train}
  if [ -f "$out/manifest.json" ]; then
    $C generate --objects "$objects" --pairs "$PAIRS" --seed "$seed" --out "$out" --workers 2 --resume "$@"
  else
    $C generate --objects "$objects" --pairs "$PAIRS" --seed "$seed" --out "$out" --workers 2 "$@"
  fi
}
generate_both() {  # the 0-90 degree set and the 0-180 degree set with depth noise
  generate "$DATA" 1
  generate "$DATA2" 2 --rot-max 180 --noise on
}
generate_campaign() {  # the campaign's three noisy sources (the ablation arms train on them too)
  generate "$DATA2" 2 --rot-max 180 --noise on
  OBJECTS=procedural:train generate "$DATAP" 4 --rot-max 180 --noise on
  generate "$DATA3" 6 --rot-max 90 --noise on
}
more_sources() {  # MORE=1: two more sources within 90 degrees, after the others
  [ "$MORE" = 1 ] || return 0
  generate "$DATA4" 20 --rot-max 90 --noise on >&2
  OBJECTS=procedural:train generate "$DATA5" 21 --rot-max 90 --noise on >&2
  echo "$DATA4 $DATA5"
}
virtual_sources() {  # the campaign's virtual-reference sources (made from its first two)
  [ "$VIRTUAL" = 1 ] || return 0
  for pair in "$DATAV:$DATA2:8" "$DATAVP:$DATAP:9"; do
    IFS=: read -r out src seed <<< "$pair"
    $C generate --virtual-from "$src" --pairs 6000 --seed "$seed" --out "$out" \
       $([ -f "$out/manifest.json" ] && echo --resume) >&2
    echo "$out"
  done
}
INIT_GIVEN=${INIT:-}

if [[ " $STAGES " == *" 1 "* ]]; then
  generate "$DATA" 1
  $C train tokenizer --data "$DATA" --out "$RUNS/tokenizer" --minutes "$TOK_MIN" $(resume_flag "$RUNS/tokenizer")
  $C train estimator --data "$DATA" --tokenizer "$RUNS/tokenizer/model" --out "$RUNS/estimator" \
     --minutes "$EST_MIN" $(resume_flag "$RUNS/estimator")
  INIT=${INIT:-$RUNS/estimator/model}
fi
if [[ " $STAGES " == *" 2 "* ]]; then
  INIT=${INIT:-$RUNS/estimator/model}
  generate_both
  tok_flag=""
  if [ -n "${TOK2:-}" ]; then
    # Optional: fine-tune the tokenizer on both sets too (measured: 4.6 -> 3.3 mm on the mixed
    # held-out pairs), but the estimator then has to relearn its token targets; without a long
    # estimator budget that costs more than the better reconstruction gains.
    $C train tokenizer --data "$DATA" "$DATA2" --init "$INIT" --out "$RUNS/tokenizer2" \
       --minutes "$TOK2_MIN" --lr 2e-4 --warmup-steps 50 $(resume_flag "$RUNS/tokenizer2")
    tok_flag="--tokenizer $RUNS/tokenizer2/model"
  fi
  $C train estimator --data "$DATA" "$DATA2" --init "$INIT" $tok_flag \
     --out "$RUNS/estimator3" --minutes "$EST2_MIN" --lr 2.5e-4 --warmup-steps 100 \
     $(resume_flag "$RUNS/estimator3")
  echo "trained: $RUNS/estimator3/model"
fi
if [[ " $STAGES " == *" 3 "* ]]; then
  INIT=${INIT:-$RUNS/estimator/model}
  generate_both
  $C train tokenizer --data "$DATA" "$DATA2" --init "$INIT" --decoder-only \
     --out "$RUNS/tokenizer3" --minutes "$DEC_MIN" --lr 2e-4 --warmup-steps 50 \
     $(resume_flag "$RUNS/tokenizer3")
  echo "trained: $RUNS/tokenizer3/estimator"
fi
if [[ " $STAGES " == *" 4 "* ]]; then
  # the stage-2 encoders (or a given INIT), not the stage-1 model an earlier stage set INIT to
  REG_INIT=${INIT_GIVEN:-$RUNS/estimator3/model}
  generate_both
  $C train estimator --data "$DATA" "$DATA2" --init "$REG_INIT" --head regression \
     --out "$RUNS/reg" --minutes "$REG_MIN" --lr 3e-4 --warmup-steps 100 $(resume_flag "$RUNS/reg")
  echo "trained: $RUNS/reg/model"
fi
if [[ " $STAGES " == *" campaign "* ]]; then
  if [[ " $STAGES " == *" 3 "* ]]; then
    INIT=$RUNS/tokenizer3/estimator
  else
    INIT=${INIT_GIVEN:-coordar/checkpoints/coordar_small}
  fi
  generate_campaign
  virtual=$(virtual_sources)
  more=$(more_sources)
  $C train estimator --data "$DATA2" "$DATAP" "$DATA3" $virtual $more --init "$INIT" --out "$RUNS/campaign" \
     --minutes "$CAMPAIGN_MIN" --plan-minutes "$PLAN_MIN" --lr "$CAMPAIGN_LR" --warmup-steps 200 \
     --rot-max-deg "$ROT_MAX" --full-mask-prob "$FULL_MASK" \
     --fusion-depth "$FUSION_DEPTH" --augment "$AUGMENT" --roll-prob "$ROLL" \
     --attention-loss "$ATTN" --threads "${THREADS:-1}" \
     --checkpoint-minutes 10 --snapshot-minutes 15 $(resume_flag "$RUNS/campaign")
  echo "trained: $RUNS/campaign/model (learning curve: python scripts/learning_curve.py $RUNS/campaign)"
fi
if [[ " $STAGES " == *" finetune "* ]]; then
  if [[ " $STAGES " == *" campaign "* ]]; then
    INIT=$RUNS/campaign/model
  else
    INIT=${INIT_GIVEN:-coordar/checkpoints/coordar_small}
  fi
  generate_campaign
  virtual=$(virtual_sources)
  more=$(MORE=1 more_sources)
  FT=$RUNS/finetune
  $C train estimator --data "$DATA2" "$DATAP" "$DATA3" $more $virtual --init "$INIT" --out "$FT" \
     --minutes "${FT_MIN:-100}" --plan-minutes "${FT_PLAN_MIN:-100}" --lr 1e-4 --warmup-steps 200 \
     --rot-max-deg 90 --full-mask-prob 1 --attention-loss 0.5 --threads "${THREADS:-1}" \
     --checkpoint-minutes 10 --snapshot-minutes 15 $(resume_flag "$FT")
  # once the plan is done: the mean of its tail, the snapshots from 60 % of the plan on and the
  # last model
  from=$(.venv/bin/python -c 'import json, sys, pathlib
run, plan_s = pathlib.Path(sys.argv[1]), 60 * float(sys.argv[2])
last = json.loads((run / "model.json").read_text())["meta"]
if last["elapsed_s"] >= 0.99 * plan_s:
    metas = [json.loads(p.read_text())["meta"] for p in run.glob("snapshots/step*.json")]
    print(min([m["step"] for m in metas if m["elapsed_s"] >= 0.6 * plan_s] + [last["step"]]))' \
    "$FT" "${FT_PLAN_MIN:-100}")
  if [ -z "$from" ]; then
    echo "finetune: the plan is not done; run the stage again to go on" >&2
  else
    .venv/bin/python scripts/average_snapshots.py "$FT" --from-step "$from" --with-model \
      --out "$FT/averaged"
    echo "trained: $FT/averaged (learning curve: python scripts/learning_curve.py $FT)"
  fi
fi
if [[ " $STAGES " == *" ablation "* ]]; then
  generate_campaign
  for arm in ${ABL_ARMS:-tokens parallel regression rgb-only}; do
    case $arm in
      tokens) flags="--head tokens" ;;
      parallel) flags="--head tokens --mask-ratio-min 1" ;;
      regression) flags="--head regression" ;;
      rgb-only) flags="--head tokens --no-query-geometry" ;;
      *) echo "unknown ablation arm: $arm" >&2; exit 2 ;;
    esac
    # one cosine over ABL_STEPS steps however many runs it takes (at most ABL_RUN_MIN each)
    steps=${ABL_STEPS:-1500}
    done_steps=$(steps_done "$RUNS/ablation/$arm")
    if [ "$done_steps" -lt "$steps" ]; then
      $C train estimator --data "$DATA2" "$DATAP" "$DATA3" \
         --tokenizer "${ABL_TOKENIZER:-coordar/checkpoints/coordar_small}" $flags \
         --out "$RUNS/ablation/$arm" --minutes "${ABL_RUN_MIN:-600}" --max-steps "$steps" \
         --rot-max-deg "$ROT_MAX" --threads "${THREADS:-1}" --checkpoint-minutes 10 \
         $(resume_flag "$RUNS/ablation/$arm")
    fi
    echo "trained: $RUNS/ablation/$arm/model ($(steps_done "$RUNS/ablation/$arm") of $steps steps)"
  done
fi
echo "copy the last trained model (RUNS/finetune/averaged) to coordar/checkpoints/coordar_small.* once the benchmark says it is better"
