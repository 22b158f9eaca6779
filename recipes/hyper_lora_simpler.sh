#!/usr/bin/env bash
# Hyper-LoRA on SIMPLER-style ManiSkill 3 tasks (`--env.type=maniskill3`), the paper's §4 protocol: a base policy
# adapted to a target domain from demos of its training tasks, evaluated on those tasks and zero-shot on held-out
# ones, per seed, the table printed by recipes/hyper_lora_results.py (mean +- std over seeds).
#
# Tasks (the ManiSkill tasks with a motion-planning solution, all offline): the base is pretrained on SOURCE_TASKS
# (grasping and stacking cubes); the target domain's training tasks (TARGET_TRAIN_TASKS) push a cube, place a sphere
# into a bin and lift a peg upright; held out (TARGET_HELDOUT_TASKS): pulling the cube to the target, an
# instruction one verb away from a trained one, as the paper holds out the middle drawer between the top and bottom
# ones (its Table 1). At GPU scale with SIMPLER's Bridge scenes installed (their ManiSkill assets in MS_ASSET_DIR),
# set the task lists to those scenes (PutCarrotOnPlateInScene-v1, PutSpoonOnTableClothInScene-v1, ...) and
# BASE_DATASET_REPO_ID to a Bridge-format LeRobotDataset.
#
# The base (BASE):
#   scratch (default)          detach trained here on the source tasks' demos (or on BASE_DATASET_REPO_ID);
#   <checkpoint dir | Hub id>  any LeRobot policy checkpoint, e.g. a SmolVLA or pi0 fine-tuned on Bridge data: it
#                              must read the recorded layout (OBS_FORMAT=bridge: observation.images.image_0, the
#                              8-d state, 7-d actions; fractal: observation.images.image).
# With TRAIN_ACTION_HEAD=1 the base's action head trains along with the adapters, as the paper trains Octo's
# diffusion head (hyper_lora_adapters.py action-head: ACT's action_head, SmolVLA's and pi0's action/time projections
# around the action expert, detach's weight-row heads).
# Methods (METHODS) and the resumable runs are those of hyper_lora_domain_adaptation.sh (recipes/hyper_lora_runs.sh);
# results: $RESULTS/<base type>/<method>/seed<k>/{train_tasks,heldout_tasks}/eval_info.json, the table:
#   python recipes/hyper_lora_results.py $RESULTS
#
# DRY_RUN=1 prints the commands instead of running them. Tiny run (tests/recipes/test_recipes_sim.py): SMALL=1 DEVICE=cpu \
#   SOURCE_TASKS=PickCube-v1 TARGET_TRAIN_TASKS=PushCube-v1 TARGET_HELDOUT_TASKS=PullCube-v1 EPISODES=1 \
#   BASE_STEPS=2 ADAPT_STEPS=2 CURVE_EVERY=0 BATCH_SIZE=4 EVAL_EPISODES=1 EPISODE_LENGTH=5 SEEDS="1000 1001" \
#   METHODS="pretrained hyper_lora_tf_dropout" OUT=<dir> bash recipes/hyper_lora_simpler.sh
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${BIN:-${VENV:-$ROOT/.venv}/bin}"  # VENV=.venv07: the LeRobot 0.7 venv of the set-up
# shellcheck source=recipes/hyper_lora_runs.sh
source "$ROOT/recipes/hyper_lora_runs.sh"
SOURCE_TASKS="${SOURCE_TASKS:-PickCube-v1,StackCube-v1}"
TARGET_TRAIN_TASKS="${TARGET_TRAIN_TASKS:-PushCube-v1,PlaceSphere-v1,LiftPegUpright-v1}"
TARGET_HELDOUT_TASKS="${TARGET_HELDOUT_TASKS:-PullCube-v1}"
BASE="${BASE:-scratch}"
OBS_FORMAT="${OBS_FORMAT:-bridge}"
EPISODES="${EPISODES:-100}"                   # demos per task, source and target
BASE_STEPS="${BASE_STEPS:-100000}"
BASE_LR="${BASE_LR:-1e-4}"
BASE_BATCH_SIZE="${BASE_BATCH_SIZE:-128}"
ADAPT_STEPS="${ADAPT_STEPS:-100000}"          # the paper's 100k steps at batch 32
BATCH_SIZE="${BATCH_SIZE:-32}"
ADAPT_LR="${ADAPT_LR:-3e-4}"                  # Octo's fine-tuning peak rate
ADAPT_WARMUP="${ADAPT_WARMUP:-$(( ADAPT_STEPS / 50 ))}"  # Octo's 2k of 100k steps
CURVE_EVERY="${CURVE_EVERY:-$(( ADAPT_STEPS / 5 ))}"
EVAL_EPISODES="${EVAL_EPISODES:-50}"
EPISODE_LENGTH="${EPISODE_LENGTH:-200}"     # the recorded solutions take longer than ManiSkill's 50-step default
METHODS="${METHODS:-pretrained mt_lora_matched mt_lora_r48 hyper_lora_mlp hyper_lora_tf hyper_lora_tf_dropout}"
SEEDS="${SEEDS:-1000 1001 1002 1003}"        # the paper's 4 seeds
CURVE_SEED="${CURVE_SEED:-${SEEDS%% *}}"
TRAIN_ACTION_HEAD="${TRAIN_ACTION_HEAD:-1}"
DEVICE="${DEVICE:-cuda}"
TEXT_ENCODER="${TEXT_ENCODER:-google-t5/t5-small}"
OUT="${OUT:-$ROOT/outputs/hyper_lora_simpler}"
RESULTS="${RESULTS:-$OUT/results}"
DETACH=(--policy.type=detach --policy.text_encoder="$TEXT_ENCODER" --policy.image_size=128)
if [ "${SMALL:-0}" = 1 ]; then
  TEXT_ENCODER=minilm
  DETACH=(--policy.type=detach --policy.text_encoder=minilm --policy.image_size=32 --policy.chunk_size=4
    --policy.n_action_steps=4 --policy.target_hidden_dim=32 --policy.target_num_hidden_layers=2 --policy.token_dim=32
    --policy.win_num_layers=1 --policy.num_refinement_steps=1)
fi
check_methods
export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}"

SPLITS=(train_tasks heldout_tasks)
declare -A SPLIT_TASKS=([train_tasks]="$TARGET_TRAIN_TASKS" [heldout_tasks]="$TARGET_HELDOUT_TASKS")
evaluate() {  # name, checkpoint, seed, results dir, eval dir, split
  eval_run "$1 $6" "$4/eval_info.json" "$5" --policy.path="$2" --env.type=maniskill3 --env.task="${SPLIT_TASKS[$6]}" \
    --env.obs_format="$OBS_FORMAT" --env.episode_length="$EPISODE_LENGTH" --eval.n_episodes="$EVAL_EPISODES" \
    --eval.batch_size=1 --policy.device="$DEVICE" --seed="$3"
}

COMMON=(--policy.device="$DEVICE" --policy.push_to_hub=false --num_workers=0 "${TRACKING_OFF[@]}")
echo "== record the motion planner's demos ($EPISODES per task): target training tasks $TARGET_TRAIN_TASKS"
record_once "$OUT/data/target" "$BIN/lerobot-hyper-maniskill-record" --env.task="$TARGET_TRAIN_TASKS" \
  --episodes_per_task="$EPISODES" --obs_format="$OBS_FORMAT" --dataset.repo_id=local/ms_target --seed=1
if [ "$BASE" = scratch ]; then
  if [ -n "${BASE_DATASET_REPO_ID:-}" ]; then
    SOURCE_DATA=(--dataset.repo_id="$BASE_DATASET_REPO_ID" ${BASE_DATASET_ROOT:+--dataset.root="$BASE_DATASET_ROOT"})
  else
    echo "== record the motion planner's demos ($EPISODES per task): source tasks $SOURCE_TASKS"
    record_once "$OUT/data/source" "$BIN/lerobot-hyper-maniskill-record" --env.task="$SOURCE_TASKS" \
      --episodes_per_task="$EPISODES" --obs_format="$OBS_FORMAT" --dataset.repo_id=local/ms_source --seed=0
    SOURCE_DATA=(--dataset.repo_id=local/ms_source --dataset.root="$OUT/data/source")
  fi
  train_run "detach base, trained on the source tasks" "$OUT/train/base" "$BASE_STEPS" "${DETACH[@]}" \
    --use_policy_training_preset=false --optimizer.type=adamw --optimizer.lr="$BASE_LR" \
    --optimizer.weight_decay=1e-4 --optimizer.grad_clip_norm=10 --scheduler.type=cosine_decay_with_warmup \
    --scheduler.num_warmup_steps=0 --scheduler.num_decay_steps="$BASE_STEPS" --scheduler.peak_lr="$BASE_LR" \
    --scheduler.decay_lr=1e-6 "${COMMON[@]}" "${SOURCE_DATA[@]}" --batch_size="$BASE_BATCH_SIZE" \
    --save_freq="$(( (BASE_STEPS + 3) / 4 ))" --seed="$CURVE_SEED"
  BASE_CKPT="$OUT/train/base/checkpoints/last/pretrained_model" BASE_NAME=detach HEAD_QUERY=--type=detach
else
  BASE_CKPT="$BASE" HEAD_QUERY=--base="$BASE"
  BASE_NAME="$("${ADAPTERS_PY[@]}" base-type --base="$BASE")"
fi

ADAPT_TRAIN_ARGS=("${COMMON[@]}" --dataset.repo_id=local/ms_target --dataset.root="$OUT/data/target"
  --batch_size="$BATCH_SIZE")
adapt_and_evaluate "$BASE_NAME" "$BASE_CKPT" "$HEAD_QUERY" "$OUT/train/$BASE_NAME" "$OUT/eval/$BASE_NAME" \
  "$RESULTS/$BASE_NAME"
run "$BIN/python" "$ROOT/recipes/hyper_lora_results.py" "$RESULTS"
