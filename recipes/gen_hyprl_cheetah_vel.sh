#!/usr/bin/env bash
# Gen-HypRL on Cheetah-Vel (paper Table 4): a SAC zoo on the training velocities, the generator conditioned on the
# target velocity, zero-shot on the 5 test velocities (Prompt-DT tasks 2, 7, 15, 23, 26), with and without
# HypFormer, average return over 200-step episodes through lerobot-eval.
#
# Defaults are a 2-core CPU size (about an hour); the paper's values are in brackets. Every size is a variable:
#   TRAIN_SPLIT=train (35 velocities)  [train; ablations train_10, train_20, train_25]
#   SAC_WARM_START=80000  one SAC over all training velocities that every velocity's SAC run starts from
#                         (zoo/warm_start.py says why)  [0: from scratch]
#   SAC_STEPS=2000 SAVE_FROM=250 SAVE_EVERY=250  per velocity  [550000 / 150000 / 500: 800 checkpoints]
#   POLICIES=10  sampled policies per test velocity, one episode each  [100]
#   STEPS=2000 (per training stage), BATCH=64  [authors: 5000 / 3000 epochs, batch 128]
#   LATENT=256 [1024]
#   ZOO=$OUT/zoo  the zoo folder: built there unless it holds one already. The velocity ablation reuses a zoo built
#                 on a larger split: ZOO=<zoo> TRAIN_SPLIT=train_10 trains on that zoo's policies and rollouts of those
#                 velocities only (recipes/gen_hyprl_cheetah_vel_ablation.sh).
# Smoke test of the whole pipeline in a few minutes: SMOKE=1 recipes/gen_hyprl_cheetah_vel.sh
set -euo pipefail
export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}" MUJOCO_GL="${MUJOCO_GL:-egl}"

if [[ "${SMOKE:-0}" == 1 ]]; then
  : "${OUT:=outputs/gen_hyprl_cheetah_vel_smoke}" "${TRAIN_SPLIT:=1,3}" "${SAC_STEPS:=400}" "${SAVE_FROM:=200}"
  : "${SAVE_EVERY:=100}" "${POLICIES:=2}" "${STEPS:=20}" "${BATCH:=16}" "${LATENT:=64}" "${TEST_TASKS:=2}"
  : "${SAC_LEARNING_STARTS:=100}" "${SAC_WARM_START:=300}"
fi
OUT="${OUT:-outputs/gen_hyprl_cheetah_vel}"
TRAIN_SPLIT="${TRAIN_SPLIT:-train}"
SAC_WARM_START="${SAC_WARM_START:-80000}" SAC_LEARNING_STARTS="${SAC_LEARNING_STARTS:-5000}"
SAC_STEPS="${SAC_STEPS:-2000}" SAVE_FROM="${SAVE_FROM:-250}" SAVE_EVERY="${SAVE_EVERY:-250}"
POLICIES="${POLICIES:-10}" STEPS="${STEPS:-2000}" BATCH="${BATCH:-64}" LATENT="${LATENT:-256}"
TEST_TASKS="${TEST_TASKS:-2 7 15 23 26}"

# 1. The zoo: SAC per training velocity, checkpoints along training, each measured; rollouts of the last ones.
ZOO="${ZOO:-$OUT/zoo}"
if [[ ! -f "$ZOO/manifest.json" ]]; then
  lerobot-hyper-zoo --source=sac --env.type=cheetah_vel --env.task="$TRAIN_SPLIT" --output_dir="$ZOO" \
    --sac_warm_start_steps="$SAC_WARM_START" --steps="$SAC_STEPS" --save_from_step="$SAVE_FROM" \
    --save_every="$SAVE_EVERY" --sac_learning_starts="$SAC_LEARNING_STARTS" --eval_episodes=1 --rollout_episodes=2
fi
EPISODES="$(python "$(dirname "$0")/zoo_split_episodes.py" "$ZOO/rollouts" "$TRAIN_SPLIT")"

# 2. Training, one lerobot-train run per stage (the condition is the velocity: no behaviour-embedding stage).
DATA=(--dataset.repo_id=local/zoo_rollouts --dataset.root="$ZOO/rollouts" --dataset.episodes="$EPISODES"
      --batch_size="$BATCH" --steps="$STEPS" --save_freq="$STEPS" --log_freq=100 --num_workers=0)
lerobot-train --policy.type=gen_hyprl --policy.stage=autoencoder --policy.zoo_path="$ZOO" \
  --policy.condition=task_parameter --policy.noise_dim=4 --policy.autoencoder_latent_dim="$LATENT" \
  --policy.device=cpu --policy.push_to_hub=false "${DATA[@]}" --output_dir="$OUT/train/autoencoder"
previous="$OUT/train/autoencoder"
for stage in hyplatent hypformer; do
  lerobot-train --policy.path="$previous/checkpoints/last/pretrained_model" --policy.stage="$stage" "${DATA[@]}" \
    --output_dir="$OUT/train/$stage"
  previous="$OUT/train/$stage"
done
CHECKPOINT="$previous/checkpoints/last/pretrained_model"

# 3. Zero-shot evaluation on the test velocities, one lerobot-eval per method (reports each velocity).
for method in hypformer generator; do
  lerobot-eval --policy.path="$CHECKPOINT" --policy.use_hypformer="$([[ $method == hypformer ]] && echo true || echo false)" \
    --policy.num_sampled_policies="$POLICIES" --env.type=cheetah_vel --env.task="$(echo $TEST_TASKS | tr ' ' ,)" \
    --eval.n_episodes="$POLICIES" --eval.batch_size="$POLICIES" --output_dir="$OUT/eval/$method/test"
done

# 4. The tables: average return per test velocity and over them; the zoo's own policies on their velocities.
TRAIN_TASKS="$(python -c "from lerobot_hyper_envs.cheetah_vel import resolve_task_indices as r; print(*r('$TRAIN_SPLIT'))")"
python "$(dirname "$0")/gen_hyprl_results.py" --metric=return --policies="$POLICIES" --zoo="$ZOO" --zoo_tasks $TRAIN_TASKS \
  --runs "HypFormer=$OUT/eval/hypformer" "w/o HypFormer=$OUT/eval/generator"
# The zoo's own policies on the test velocities: every policy of the nearest training velocity.
python "$(dirname "$0")/zoo_nearest_baseline.py" --zoo="$ZOO" --train="$TRAIN_SPLIT" --test $TEST_TASKS
