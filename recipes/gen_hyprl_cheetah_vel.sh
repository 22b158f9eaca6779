#!/usr/bin/env bash
# Gen-HypRL on Cheetah-Vel (paper Table 4): a SAC zoo on the training velocities, the generator conditioned on the
# target velocity, zero-shot on the 5 test velocities (Prompt-DT tasks 2, 7, 15, 23, 26), with and without
# HypFormer, average return over 200-step episodes through lerobot-eval.
#
# Defaults are a 2-core CPU size (hours); the paper's values are in brackets. Every size is an environment variable:
#   TRAIN_SPLIT=train_10  [train (35 velocities); ablations train_10, train_20, train_25]
#   SAC_STEPS=60000 SAVE_FROM=40000 SAVE_EVERY=1000  [550000 / 150000 / 500: 800 checkpoints per velocity]
#   POLICIES=10  sampled policies per test velocity, one episode each  [100]
#   STEPS=3000 (per training stage), BATCH=64  [authors: 5000 / 3000 epochs, batch 128]
#   LATENT=1024 [1024]
# Smoke test of the whole pipeline in a few minutes: SMOKE=1 recipes/gen_hyprl_cheetah_vel.sh
set -euo pipefail
export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}" MUJOCO_GL="${MUJOCO_GL:-egl}"

if [[ "${SMOKE:-0}" == 1 ]]; then
  : "${OUT:=outputs/gen_hyprl_cheetah_vel_smoke}" "${TRAIN_SPLIT:=1,3}" "${SAC_STEPS:=400}" "${SAVE_FROM:=200}"
  : "${SAVE_EVERY:=100}" "${POLICIES:=2}" "${STEPS:=20}" "${BATCH:=16}" "${LATENT:=64}" "${TEST_TASKS:=2}"
  : "${SAC_LEARNING_STARTS:=100}"
fi
OUT="${OUT:-outputs/gen_hyprl_cheetah_vel}"
TRAIN_SPLIT="${TRAIN_SPLIT:-train_10}"
SAC_STEPS="${SAC_STEPS:-60000}" SAVE_FROM="${SAVE_FROM:-40000}" SAVE_EVERY="${SAVE_EVERY:-1000}"
SAC_LEARNING_STARTS="${SAC_LEARNING_STARTS:-10000}"
POLICIES="${POLICIES:-10}" STEPS="${STEPS:-3000}" BATCH="${BATCH:-64}" LATENT="${LATENT:-1024}"
TEST_TASKS="${TEST_TASKS:-2 7 15 23 26}"

# 1. The zoo: SAC per training velocity, checkpoints along training, each measured; rollouts of the last ones.
lerobot-hyper-zoo --source=sac --env.type=cheetah_vel --env.task="$TRAIN_SPLIT" --output_dir="$OUT/zoo" \
  --steps="$SAC_STEPS" --save_from_step="$SAVE_FROM" --save_every="$SAVE_EVERY" \
  --sac_learning_starts="$SAC_LEARNING_STARTS" --eval_episodes=1 --rollout_episodes=2

# 2. Training, one lerobot-train run per stage (the condition is the velocity: no behaviour-embedding stage).
DATA=(--dataset.repo_id=local/zoo_rollouts --dataset.root="$OUT/zoo/rollouts" --batch_size="$BATCH"
      --steps="$STEPS" --save_freq="$STEPS" --log_freq=100 --num_workers=0)
lerobot-train --policy.type=gen_hyprl --policy.stage=autoencoder --policy.zoo_path="$OUT/zoo" \
  --policy.condition=task_parameter --policy.noise_dim=4 --policy.autoencoder_latent_dim="$LATENT" \
  --policy.device=cpu --policy.push_to_hub=false "${DATA[@]}" --output_dir="$OUT/train/autoencoder"
previous="$OUT/train/autoencoder"
for stage in hyplatent hypformer; do
  lerobot-train --policy.path="$previous/checkpoints/last/pretrained_model" --policy.stage="$stage" "${DATA[@]}" \
    --output_dir="$OUT/train/$stage"
  previous="$OUT/train/$stage"
done
CHECKPOINT="$previous/checkpoints/last/pretrained_model"

# 3. Zero-shot evaluation on each test velocity (LeRobot 0.4.4 evaluates one velocity per lerobot-eval run).
for task in $TEST_TASKS; do
  for method in hypformer generator; do
    lerobot-eval --policy.path="$CHECKPOINT" --policy.use_hypformer="$([[ $method == hypformer ]] && echo true || echo false)" \
      --policy.num_sampled_policies="$POLICIES" --env.type=cheetah_vel --env.task="$task" \
      --eval.n_episodes="$POLICIES" --eval.batch_size="$POLICIES" --output_dir="$OUT/eval/$method/task_$task"
  done
done

# 4. The table: average return per test velocity and over them, and the zoo's own policies on their velocities.
python "$(dirname "$0")/gen_hyprl_results.py" --metric=return --policies="$POLICIES" --zoo="$OUT/zoo" \
  --runs "HypFormer=$OUT/eval/hypformer" "w/o HypFormer=$OUT/eval/generator"
