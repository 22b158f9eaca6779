#!/usr/bin/env bash
# DeTaCH on LIBERO-90 (paper §4.1, Appendix A.6.1): train on the 80 training tasks, evaluate each with lerobot-eval
# in LeRobot's own LIBERO simulator (`--env.type=libero`), then adapt to each of the 10 held-out tasks from K=3
# demos (`lerobot-hyper-adapt`, 1000 steps) and evaluate those. GPU scale by default; sizes are environment variables.
#
# Data: a LIBERO-90 LeRobotDataset whose episodes come in task order, EPISODES_PER_TASK each (default the Hub's
# yzembodied/libero_90_image, 90 x 50, wrist camera `wrist_image`; or `lerobot-hyper-libero-replay --keep_failed=true`
# of LIBERO's 90 hdf5 files). A wrist camera named otherwise than `image2` is mapped at evaluation with LeRobot's
# --rename_map (WRIST_KEY). The split comes from `python -m lerobot_hyper_envs.libero.splits`.
# Paper protocol, the clean one of its main tables (Appendix A.9.4, A.7.2): the agent-view camera only, no action
# chunking, ImageNet ResNet-18 fine-tuned (BatchNorm frozen), 128x128 images, batch 256, AdamW 1e-4 with a cosine
# schedule decaying over the run's own STEPS (200 epochs), T5-small, 50 evaluation episodes per task. Training
# generates the batch's up to 80 distinct instructions in checkpointed chunks (CHUNK instructions at a time).
# Downloads at run time (not possible on a machine without Hub access): the dataset, T5-small and torchvision's
# ImageNet weights; BACKBONE_WEIGHTS= (empty) trains the ResNet from scratch instead, TEXT_ENCODER=minilm uses the
# offline encoder. DRY_RUN=1 prints the commands instead of running them.
#
# Tiny run (what tests/recipes/test_recipes_sim.py runs on a CPU): a replayed dataset and explicit ids instead of the split:
#   DATASET_REPO_ID=local/x DATASET_ROOT=<replayed> TRAIN_EPISODES=all TRAIN_TASK_IDS='[0]' HELD_OUT_TASK_IDS='[0]' \
#   STEPS=2 BATCH_SIZE=4 EVAL_EPISODES=1 EPISODE_LENGTH=8 ADAPT_STEPS=2 SMALL=1 DEVICE=cpu bash recipes/detach_libero90.sh
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${VENV:-$ROOT/.venv}/bin"  # VENV=.venv07: the LeRobot 0.7 venv of the set-up
# Experiment tracking off: --wandb.enable=false on LeRobot 0.4.4, --trackio.enable=false on 0.7.
TRACKING_OFF="$("$BIN/python" -c 'from lerobot_hyper.lerobot_compat import tracking_disabled_flags as f; print(*f())')"
DATASET_REPO_ID="${DATASET_REPO_ID:-yzembodied/libero_90_image}"
DATASET_ROOT="${DATASET_ROOT:-}"
EPISODES_PER_TASK="${EPISODES_PER_TASK:-50}"
WRIST_KEY="${WRIST_KEY:-observation.images.wrist_image}"   # the dataset's wrist camera key
STEPS="${STEPS:-400000}"
BATCH_SIZE="${BATCH_SIZE:-256}"
EVAL_EPISODES="${EVAL_EPISODES:-50}"
EPISODE_LENGTH="${EPISODE_LENGTH:-}"        # default: LeRobot's 400 steps for LIBERO-90
ADAPT_STEPS="${ADAPT_STEPS:-1000}"
K_SHOT="${K_SHOT:-3}"
DEVICE="${DEVICE:-cuda}"
TEXT_ENCODER="${TEXT_ENCODER:-google-t5/t5-small}"
BACKBONE_WEIGHTS="${BACKBONE_WEIGHTS-ResNet18_Weights.IMAGENET1K_V1}"
CAMERA="${CAMERA:-observation.images.image}"   # the agent view
CHUNK="${CHUNK:-8}"
OUT="${OUT:-$ROOT/outputs/detach_libero90_$(date +%Y%m%d_%H%M%S)}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
ROOT_ARG=(); [ -n "$DATASET_ROOT" ] && ROOT_ARG=(--dataset.root="$DATASET_ROOT")
LENGTH_ARG=(); [ -n "$EPISODE_LENGTH" ] && LENGTH_ARG=(--env.episode_length="$EPISODE_LENGTH")
RENAME_ARG=(); [ "$WRIST_KEY" != observation.images.image2 ] && \
  RENAME_ARG=(--rename_map="{\"observation.images.image2\": \"$WRIST_KEY\"}")
POLICY_ARGS=(--policy.text_encoder="$TEXT_ENCODER" --policy.image_size=128 --policy.chunk_size=1
  --policy.n_action_steps=1 --policy.camera_keys="[$CAMERA]" --policy.optimizer_lr=1e-4
  --policy.scheduler_decay_steps="$STEPS" --policy.max_instructions_per_chunk="$CHUNK")
[ -n "$BACKBONE_WEIGHTS" ] && POLICY_ARGS+=(--policy.pretrained_backbone_weights="$BACKBONE_WEIGHTS")
if [ "${SMALL:-0}" = 1 ]; then   # a model two CPU cores train in seconds
  POLICY_ARGS=(--policy.text_encoder=minilm --policy.image_size=32 --policy.chunk_size=4 --policy.n_action_steps=4
    --policy.target_hidden_dim=32 --policy.target_num_hidden_layers=2 --policy.token_dim=32 --policy.win_num_layers=1
    --policy.num_refinement_steps=1 --policy.scheduler_decay_steps="$STEPS")
fi
run() { if [ "${DRY_RUN:-0}" = 1 ]; then printf '%q ' "$@"; echo; else "$@"; fi; }

split() {  # split key -> the JSON list the splits module prints
  "$BIN/python" -m lerobot_hyper_envs.libero.splits --dataset.repo_id="$DATASET_REPO_ID" ${DATASET_ROOT:+--dataset.root="$DATASET_ROOT"} \
    --split="$1" --episodes_per_task="$EPISODES_PER_TASK" | "$BIN/python" -c "import json,sys; print(json.load(sys.stdin)['$2'])"
}
TRAIN_EPISODES="${TRAIN_EPISODES:-$(split train dataset.episodes)}"
TRAIN_TASK_IDS="${TRAIN_TASK_IDS:-$(split train env.task_ids)}"
HELD_OUT_TASK_IDS="${HELD_OUT_TASK_IDS:-$(split held_out env.task_ids)}"
EPISODES_ARG=(); [ "$TRAIN_EPISODES" != all ] && EPISODES_ARG=(--dataset.episodes="$TRAIN_EPISODES")

echo "== 1/3 train detach on the training tasks of $DATASET_REPO_ID ($STEPS steps, batch $BATCH_SIZE)"
run "$BIN/lerobot-train" --policy.type=detach "${POLICY_ARGS[@]}" --policy.device="$DEVICE" --policy.push_to_hub=false \
  --dataset.repo_id="$DATASET_REPO_ID" "${ROOT_ARG[@]}" "${EPISODES_ARG[@]}" --batch_size="$BATCH_SIZE" \
  --steps="$STEPS" --save_freq="$STEPS" --num_workers="${NUM_WORKERS:-4}" $TRACKING_OFF \
  --output_dir="$OUT/train"
CKPT="$OUT/train/checkpoints/last/pretrained_model"

echo "== 2/3 lerobot-eval --env.type=libero on LIBERO-90 tasks $TRAIN_TASK_IDS, $EVAL_EPISODES episodes each"
run "$BIN/lerobot-eval" --policy.path="$CKPT" --env.type=libero --env.task=libero_90 --env.task_ids="$TRAIN_TASK_IDS" \
  "${LENGTH_ARG[@]}" "${RENAME_ARG[@]}" --eval.n_episodes="$EVAL_EPISODES" --eval.batch_size=1 \
  --policy.device="$DEVICE" --output_dir="$OUT/eval_train"
run "$BIN/python" "$ROOT/recipes/print_success.py" "$OUT/eval_train/eval_info.json"

echo "== 3/3 few-shot: adapt to each held-out task from $K_SHOT demos ($ADAPT_STEPS steps), then lerobot-eval"
for task_id in $("$BIN/python" -c "import json; print(*json.loads('$HELD_OUT_TASK_IDS'))"); do
  first=$((task_id * EPISODES_PER_TASK))
  episodes="$([ "$TRAIN_EPISODES" = all ] && echo '[0]' || seq -s, "$first" "$((first + K_SHOT - 1))" | sed 's/.*/[&]/')"
  run "$BIN/lerobot-hyper-adapt" --policy.path="$CKPT" --dataset.repo_id="$DATASET_REPO_ID" "${ROOT_ARG[@]}" \
    --dataset.episodes="$episodes" --steps="$ADAPT_STEPS" --output_dir="$OUT/adapted/task$task_id"
  run "$BIN/lerobot-eval" --policy.path="$OUT/adapted/task$task_id/pretrained_model" --env.type=libero \
    --env.task=libero_90 --env.task_ids="[$task_id]" "${LENGTH_ARG[@]}" "${RENAME_ARG[@]}" \
    --eval.n_episodes="$EVAL_EPISODES" --eval.batch_size=1 --policy.device="$DEVICE" --output_dir="$OUT/eval_adapted/task$task_id"
  run "$BIN/python" "$ROOT/recipes/print_success.py" "$OUT/eval_adapted/task$task_id/eval_info.json"
done
