#!/usr/bin/env bash
# The ablation rows of docs/results.md: each row retrains stage 2 (the generator) with one
# budget and seed on the shipped UD-VAE (runs/nano-v3/vae: the VAE inside
# marrs/weights/nano); "whole" (no unit division) first trains its own whole-body VAE
# with the shipped VAE's budget. The table in docs/results.md was measured with the VAE
# shipped before the linear path and the position loss (commit 604e82c, runs/nano-v2). Finished rows are skipped, interrupted ones resumed.
# Usage: scripts/ablations.sh [ROW ...]        train (default: every row)
#        scripts/ablations.sh eval [ROW ...]   evaluate trained rows not yet evaluated, and
#                                              merge every evaluated row into one table
# Evaluation: 1000 samples x 5 repeats per split (2 with APE/AVE and success), seed 0,
# the same draws for every row (they depend only on seed, split and repeat).
set -euo pipefail
cd "$(dirname "$0")/.."
R=${REACTOR:-.venv/bin/reactor}
DATA=${DATA:-build/synth/xsub.train.h5}
VAE=${VAE:-runs/nano-v3/vae}
STEPS=${STEPS:-1000}
COMMON=(--data "$DATA" --size nano --lr 5e-4 --warmup 200 --seed 0 --threads 1)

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
PROTOCOL=(--samples 1000 --repeats 5 --kinematic-repeats 2 --seed 0 --threads 1)

if [ "$MODE" = eval ]; then
  ref=runs/ablation/real
  [ -e "$ref.json" ] || $R eval --rows real "${PROTOCOL[@]}" --out "$ref" > "$ref.log" 2>&1
  done_rows=("$ref.json")
  shipped=runs/ablation/shipped  # marrs/weights/nano, under the same protocol
  [ -e "$shipped.json" ] || $R eval --rows none --model "nano (shipped)=marrs/weights/nano" "${PROTOCOL[@]}" \
    --out "$shipped" > "$shipped.log" 2>&1
  done_rows+=("$shipped.json")
  for row in "${ROWS[@]}"; do
    out=runs/ablation/$row
    grep -qs '"wall_s"' "$out/generator.json" || { echo "== $row: not trained yet"; continue; }
    at=""; [ "$row" = offline ] && at=@offline
    if [ ! -e "$out/eval.json" ]; then
      echo "== $row: evaluating ($(date +%T))"
      $R eval --rows none --model "$row=$out/generator/best$at" "${PROTOCOL[@]}" --out "$out/eval" \
        > "$out/eval.log" 2>&1
    fi
    done_rows+=("$out/eval.json")
  done
  $R eval merge "${done_rows[@]}" --out runs/ablation/table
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
  out=runs/ablation/$row
  mkdir -p "$out"
  # shellcheck disable=SC2086
  if [ "$row" = whole ]; then
    stage vae "$out" --steps 1200 --batch 64 --lr 2e-3 ${ARGS[$row]}
  elif [ ! -e "$out/vae" ]; then
    cp -r "$VAE" "$out/vae"
  fi
  # shellcheck disable=SC2086
  stage generator "$out" --steps "$STEPS" --batch 64 ${ARGS[$row]}
done
