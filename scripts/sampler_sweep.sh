#!/usr/bin/env bash
# Sampling settings chosen on validation data (issues 16 and 17): one `reactor eval` run whose
# rows are the same checkpoint at each setting (DDIM steps, temperature), on a validation split
# of new subjects (synthetic seed 1: none of them in the train or test split), so the choice
# never sees the test split. The chosen setting is then measured on the test protocol and
# timed with `reactor bench model --model PATH,SETTING`.
#
#   scripts/sampler_sweep.sh                       # the shipped nano, the default grid
#   MODEL=runs/x/generator/best SETTINGS="steps=10 steps=4" scripts/sampler_sweep.sh
#
# Environment: MODEL (checkpoint), SETTINGS (space-separated KEY=VALUE[,KEY=VALUE] sets),
# VAL (validation data folder, made here if missing), SAMPLES, REPEATS, KREPEATS, OUT,
# REACTOR (the reactor command), THREADS.
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL=${MODEL:-marrs/weights/nano}
VAL=${VAL:-build/synth-val}
OUT=${OUT:-build/eval/sweep}
SAMPLES=${SAMPLES:-1000}
REPEATS=${REPEATS:-5}
KREPEATS=${KREPEATS:-3}
THREADS=${THREADS:-1}
REACTOR=${REACTOR:-.venv/bin/reactor}
SETTINGS=${SETTINGS:-"steps=10 steps=5 steps=3 steps=2 steps=1 steps=10,temperature=0.7 steps=5,temperature=0.7 steps=3,temperature=0.7 steps=2,temperature=0.7"}

if [ ! -f "$VAL/xsub.test.h5" ]; then
  # 1000 validation clips of 20 new subjects; the train file is only what the protocol loads
  "$REACTOR" dataset synth --out "$VAL" --seed 1 --train 120 --test 1000
fi
rows=()
for s in $SETTINGS; do
  name=${s//steps=/s}; name=${name//temperature=/T}; name=${name//,/ }
  rows+=(--model "$name=$MODEL,$s")
done
"$REACTOR" eval --rows none "${rows[@]}" --data "$VAL/xsub.train.h5" --any-data --splits test \
  --samples "$SAMPLES" --repeats "$REPEATS" --kinematic-repeats "$KREPEATS" --threads "$THREADS" --out "$OUT"
