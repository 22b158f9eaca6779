#!/usr/bin/env bash
# Gen-HypRL's Cheetah-Vel ablation over the number of training velocities (paper: 10 and 35; the issue adds 20, 25):
# one zoo on all 35 training velocities, then recipes/gen_hyprl_cheetah_vel.sh trained on each nested split of it
# (tasks.py: train_10 within train_20 within train_25 within train), evaluated on the same 5 test velocities.
# Every size variable of gen_hyprl_cheetah_vel.sh applies. The zoo's shared SAC warm start (SAC_WARM_START) saw all
# 35 training velocities, so smaller splits inherit that start; their generators see only their split's policies.
set -euo pipefail
OUT="${OUT:-outputs/gen_hyprl_cheetah_vel}"
SPLITS="${SPLITS:-train train_25 train_20 train_10}"
POLICIES="${POLICIES:-10}" TEST_TASKS="${TEST_TASKS:-2 7 15 23 26}"
for split in $SPLITS; do
  ZOO="$OUT/zoo" TRAIN_SPLIT="$split" OUT="$OUT/$split" POLICIES="$POLICIES" TEST_TASKS="$TEST_TASKS" bash "$(dirname "$0")/gen_hyprl_cheetah_vel.sh"
done
python "$(dirname "$0")/cheetah_vel_ablation_table.py" --policies="$POLICIES" --zoo="$OUT/zoo" --test $TEST_TASKS \
  --runs $(for s in $SPLITS; do echo "$OUT/$s"; done)
