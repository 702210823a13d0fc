#!/usr/bin/env bash
# The ablation rows of docs/results.md, three training seeds each: every row retrains stage
# 2 (the generator) with one budget on the shipped UD-VAE (marrs/weights/nano, taken with
# `reactor train generator --vae`); "whole" (no unit division) first trains its own
# whole-body VAE with the shipped VAE's budget (1200 steps), per seed. Finished runs are
# skipped, interrupted ones resumed. Runs: RUNS/ROW/sSEED (RUNS: runs/ablation).
# Usage: scripts/ablations.sh [ROW ...]        train (default: every row, every seed)
#        scripts/ablations.sh eval [ROW ...]   evaluate trained runs not yet evaluated, merge
#                                              them into RUNS/table.{md,json} (one row
#                                              per run) and RUNS/seeds.{md,json} (one
#                                              row per ablation: mean over seeds, intervals over
#                                              seeds and over sampling)
# Environment: SEEDS (default "0 1 2"), STEPS (generator steps, default 2800: the shipped
# recipe's), VAE (default marrs/weights/nano), RUNS (default runs/ablation), SAMPLES, REPEATS
# and KREPEATS (the protocol below), WHOLE_VAE=shared (the whole-body row trains one VAE,
# with seed 0, and every seed's generator uses it: the seeds then vary the generator only,
# like the other rows, whose VAE is the shipped one), SAMPLING (sampling options for every
# trained row, e.g. "temperature=1.0"; default: each checkpoint's own, which is the nano
# config's: temperature 0.3 since it was chosen on validation) with EVAL (the evaluation's
# file stem in each run, default "eval"), REACTOR, DATA.
# Evaluation: SAMPLES 1000 x REPEATS 5 per split (KREPEATS 2 with APE/AVE and success), seed 0,
# the same draws for every run (they depend only on seed, split and repeat).
# Cost (docs/results.md, "Ablations"): about 38 min per run on one quiet core at 2800 steps
# (0.69 s per generator step + ~6 min of evaluation), 24 runs: ~16 h of one core.
set -euo pipefail
cd "$(dirname "$0")/.."
R=${REACTOR:-.venv/bin/reactor}
PY=${PYTHON:-.venv/bin/python}
DATA=${DATA:-build/synth/xsub.train.h5}
VAE=${VAE:-marrs/weights/nano}
STEPS=${STEPS:-2800}
RUNS=${RUNS:-runs/ablation}
WHOLE_VAE=${WHOLE_VAE:-per-seed}
case $WHOLE_VAE in per-seed|shared) ;; *) echo "WHOLE_VAE=$WHOLE_VAE: per-seed or shared" >&2; exit 2;; esac
read -r -a SEED_LIST <<< "${SEEDS:-0 1 2}"
COMMON=(--data "$DATA" --size nano --lr 5e-4 --warmup 200 --threads 1)

declare -A ARGS=(
  [marrs]=""
  [aum_none]="--aum none"
  [aum_body_to_hands]="--aum body_to_hands"
  [aum_hands_to_body]="--aum hands_to_body"
  [offline]="--offline"
  [l2]="--head l2"
  [concat]="--fuse concat"
  [whole]="--units whole"
)
MODE=train
[ "${1:-}" = eval ] && { MODE=eval; shift; }
ROWS=("$@")
ALL=(marrs aum_none aum_body_to_hands aum_hands_to_body offline l2 concat whole)
[ ${#ROWS[@]} -eq 0 ] && ROWS=("${ALL[@]}")
PROTOCOL=(--samples "${SAMPLES:-1000}" --repeats "${REPEATS:-5}" --kinematic-repeats "${KREPEATS:-2}"
          --seed 0 --threads 1)

if [ "$MODE" = eval ]; then
  mkdir -p "$RUNS"
  ref=$RUNS/real
  [ -e "$ref.json" ] || $R eval --rows real "${PROTOCOL[@]}" --out "$ref" > "$ref.log" 2>&1
  done_rows=("$ref.json")
  shipped=$RUNS/shipped  # marrs/weights/nano, under the same protocol
  [ -e "$shipped.json" ] || $R eval --rows none --model "nano (shipped)=marrs/weights/nano" "${PROTOCOL[@]}" \
    --out "$shipped" > "$shipped.log" 2>&1
  done_rows+=("$shipped.json")
  for row in "${ROWS[@]}"; do
    for seed in "${SEED_LIST[@]}"; do
      out=$RUNS/$row/s$seed
      grep -qs '"wall_s"' "$out/generator.json" || { echo "== $row seed $seed: not trained yet"; continue; }
      at=""; [ "$row" = offline ] && at=@offline
      ev=$out/${EVAL:-eval}
      if [ ! -e "$ev.json" ]; then
        echo "== $row seed $seed: evaluating ($(date +%T))"
        $R eval --rows none --model "$row/s$seed=$out/generator/best$at${SAMPLING:+,$SAMPLING}" \
          "${PROTOCOL[@]}" --out "$ev" > "$ev.log" 2>&1
      fi
      done_rows+=("$ev.json")
    done
  done
  $R eval merge "${done_rows[@]}" --out "$RUNS/table"
  $PY -m marrs.eval.seeds "$RUNS/table.json" --out "$RUNS/seeds"
  exit 0
fi

# stage STAGE OUT ARGS...: train one stage unless its summary exists; resume if interrupted
stage() {
  local name=$1 out=$2; shift 2
  if grep -qs '"wall_s"' "$out/$name.json"; then echo "== $out $name: trained"; return; fi
  local resume=""; [ -e "$out/$name/last" ] && resume=--resume
  echo "== $out $name: training $resume ($(date +%T))"
  # shellcheck disable=SC2086
  $R train "$name" "${COMMON[@]}" --out "$out" "$@" $resume > "$out/$name.tmp" 2> "$out/$name.err"
  mv "$out/$name.tmp" "$out/$name.json"
}

for row in "${ROWS[@]}"; do
  [ -n "${ARGS[$row]+x}" ] || { echo "unknown row $row; rows: ${!ARGS[*]}" >&2; exit 2; }
  for seed in "${SEED_LIST[@]}"; do
    out=$RUNS/$row/s$seed
    mkdir -p "$out"
    # shellcheck disable=SC2086
    vae=(--vae "$VAE")
    if [ "$row" = whole ]; then  # its own whole-body VAE: per seed, or seed 0's for every seed
      vout=$out vseed=$seed
      [ "$WHOLE_VAE" = shared ] && vout=$RUNS/whole/s0 vseed=0
      mkdir -p "$vout"
      # shellcheck disable=SC2086
      stage vae "$vout" --seed "$vseed" --steps 1200 --batch 64 --lr 2e-3 ${ARGS[$row]}
      vae=(--vae "$vout/vae/best")
    fi
    # shellcheck disable=SC2086
    stage generator "$out" --seed "$seed" --steps "$STEPS" --batch 64 "${vae[@]}" ${ARGS[$row]}
  done
done
