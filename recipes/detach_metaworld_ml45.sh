#!/usr/bin/env bash
# DeTaCH on Meta-World ML45 (paper §4.1, Appendix A.7): 100 scripted-expert demos per ML45 training task
# (`lerobot-hyper-record`), train detach, evaluate every training task with lerobot-eval in LeRobot's own Meta-World
# env, then adapt to each of the 5 ML45 test tasks from K=3 demos (`lerobot-hyper-adapt`) and evaluate those.
# Paper protocol, the clean one of its main tables (Appendix A.9.4, A.7.2): the one agent-view camera, no action
# chunking, ImageNet ResNet-18 fine-tuned (BatchNorm frozen), 128x128 images, batch 256, AdamW 1e-4 with a cosine
# schedule decaying over the run's own STEPS (200 epochs), T5-small, 50 evaluation episodes per task. Training
# generates the batch's up to 45 distinct instructions in checkpointed chunks (CHUNK instructions at a time).
# Downloads at run time (not possible on a machine without Hub access): T5-small and torchvision's ImageNet
# weights; BACKBONE_WEIGHTS= (empty) trains the ResNet from scratch, TEXT_ENCODER=minilm uses the offline encoder.
# Evaluation runs in mw_multitask (the same simulator, camera and success as LeRobot's --env.type=metaworld, at a
# fraction of its rendering cost); EVAL_ENV=metaworld uses LeRobot's own env. DRY_RUN=1 prints the commands.
#
# Tiny run (tests/recipes/test_recipes_sim.py; EVAL=0 skips the lerobot-eval runs, whose 500-step 480x480 Meta-World episodes
# take minutes on a CPU and are covered by tests/test_cli_end_to_end.py):
#   TRAIN_TASKS=reach-v3 TEST_TASKS=reach-v3 EPISODES=1 K_SHOT=1 STEPS=2 BATCH_SIZE=4 ADAPT_STEPS=2 EVAL=0 \
#   IMAGE_SIZE=32 SMALL=1 DEVICE=cpu bash recipes/detach_metaworld_ml45.sh
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${VENV:-$ROOT/.venv}/bin"  # VENV=.venv07: the LeRobot 0.7 venv of the set-up
# Experiment tracking off: --wandb.enable=false on LeRobot 0.4.4, --trackio.enable=false on 0.7.
TRACKING_OFF="$("$BIN/python" -c 'from lerobot_hyper.lerobot_compat import tracking_disabled_flags as f; print(*f())')"
tasks_of() { "$BIN/python" -c "from lerobot_hyper_envs.metaworld.splits import resolve_tasks; print(','.join(resolve_tasks('$1')))"; }
TRAIN_TASKS="${TRAIN_TASKS:-$(tasks_of ML45_train)}"
TEST_TASKS="${TEST_TASKS:-$(tasks_of ML45_test)}"
EPISODES="${EPISODES:-100}"
K_SHOT="${K_SHOT:-3}"
STEPS="${STEPS:-300000}"
BATCH_SIZE="${BATCH_SIZE:-256}"
ADAPT_STEPS="${ADAPT_STEPS:-1000}"
EVAL_EPISODES="${EVAL_EPISODES:-50}"
IMAGE_SIZE="${IMAGE_SIZE:-128}"
DEVICE="${DEVICE:-cuda}"
TEXT_ENCODER="${TEXT_ENCODER:-google-t5/t5-small}"
BACKBONE_WEIGHTS="${BACKBONE_WEIGHTS-ResNet18_Weights.IMAGENET1K_V1}"
CHUNK="${CHUNK:-8}"
EVAL_ENV="${EVAL_ENV:-mw_multitask}"
OUT="${OUT:-$ROOT/outputs/detach_ml45_$(date +%Y%m%d_%H%M%S)}"
export MUJOCO_GL="${MUJOCO_GL:-egl}"
POLICY_ARGS=(--policy.text_encoder="$TEXT_ENCODER" --policy.image_size="$IMAGE_SIZE" --policy.chunk_size=1
  --policy.n_action_steps=1 --policy.optimizer_lr=1e-4 --policy.scheduler_decay_steps="$STEPS"
  --policy.max_instructions_per_chunk="$CHUNK")
[ -n "$BACKBONE_WEIGHTS" ] && POLICY_ARGS+=(--policy.pretrained_backbone_weights="$BACKBONE_WEIGHTS")
if [ "${SMALL:-0}" = 1 ]; then
  POLICY_ARGS=(--policy.text_encoder=minilm --policy.image_size=32 --policy.chunk_size=4 --policy.n_action_steps=4
    --policy.target_hidden_dim=32 --policy.target_num_hidden_layers=2 --policy.token_dim=32 --policy.win_num_layers=1
    --policy.num_refinement_steps=1 --policy.scheduler_decay_steps="$STEPS")
fi
run() { if [ "${DRY_RUN:-0}" = 1 ]; then printf '%q ' "$@"; echo; else "$@"; fi; }

echo "== 1/4 record $EPISODES expert demos per training task, $K_SHOT per test task"
run "$BIN/lerobot-hyper-record" --env.task="$TRAIN_TASKS" --episodes_per_task="$EPISODES" --image_size="$IMAGE_SIZE" \
  --dataset.root="$OUT/data/train" --dataset.repo_id=local/ml45_train --seed=0
run "$BIN/lerobot-hyper-record" --env.task="$TEST_TASKS" --episodes_per_task="$K_SHOT" --image_size="$IMAGE_SIZE" \
  --dataset.root="$OUT/data/test" --dataset.repo_id=local/ml45_test --seed=1

echo "== 2/4 train detach ($STEPS steps, batch $BATCH_SIZE)"
run "$BIN/lerobot-train" --policy.type=detach "${POLICY_ARGS[@]}" --policy.device="$DEVICE" --policy.push_to_hub=false \
  --dataset.repo_id=local/ml45_train --dataset.root="$OUT/data/train" --batch_size="$BATCH_SIZE" --steps="$STEPS" \
  --save_freq="$STEPS" --num_workers="${NUM_WORKERS:-4}" $TRACKING_OFF --output_dir="$OUT/train"
CKPT="$OUT/train/checkpoints/last/pretrained_model"

evaluate() {  # checkpoint tasks output_dir
  if [ "${EVAL:-1}" != 1 ]; then echo "   lerobot-eval skipped (EVAL=${EVAL})"; return; fi
  local size=(); [ "$EVAL_ENV" = mw_multitask ] && size=(--env.observation_size="$IMAGE_SIZE")
  run "$BIN/lerobot-eval" --policy.path="$1" --env.type="$EVAL_ENV" --env.task="$2" "${size[@]}" \
    --eval.n_episodes="$EVAL_EPISODES" --eval.batch_size=1 --policy.device="$DEVICE" --output_dir="$3"
  run "$BIN/python" "$ROOT/recipes/print_success.py" "$3/eval_info.json"
}
echo "== 3/4 lerobot-eval --env.type=metaworld on the training tasks, $EVAL_EPISODES episodes each"
evaluate "$CKPT" "$TRAIN_TASKS" "$OUT/eval_train"

echo "== 4/4 few-shot: adapt to each test task from its $K_SHOT demos ($ADAPT_STEPS steps), then lerobot-eval"
IFS=, read -ra TESTS <<< "$TEST_TASKS"
for task in "${TESTS[@]}"; do
  [ "${DRY_RUN:-0}" = 1 ] && [ ! -d "$OUT/data/test" ] && { echo "(adaptation to $task: needs the recorded test demos)"; continue; }
  episodes="$("$BIN/python" -c "from lerobot.datasets.lerobot_dataset import LeRobotDatasetMetadata as M
from lerobot_hyper_envs.metaworld.splits import TASK_DESCRIPTIONS as T
meta = M('local/ml45_test', root='$OUT/data/test')
print([int(row['episode_index']) for row in meta.episodes if row['tasks'][0] == T['$task']])")"
  run "$BIN/lerobot-hyper-adapt" --policy.path="$CKPT" --dataset.repo_id=local/ml45_test --dataset.root="$OUT/data/test" \
    --dataset.episodes="$episodes" --steps="$ADAPT_STEPS" --output_dir="$OUT/adapted/$task"
  evaluate "$OUT/adapted/$task/pretrained_model" "$task" "$OUT/eval_adapted/$task"
done
