#!/usr/bin/env bash
# Reproduces the README's first DeTaCH result on this CPU: 3 Meta-World tasks x 20 scripted-expert demos, detach
# trained with a 3000-step cosine schedule and evaluated at its step-1000 checkpoint with lerobot-eval in LeRobot's
# own Meta-World env (the run was stopped there for CPU time; the schedule, not the stop, defines the LR curve).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
OUT="${OUT:-$ROOT/outputs/detach_mw3}"
TASKS=drawer-close-v3,button-press-topdown-v3,reach-v3
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"

# Record + train (the evaluation step of the generic recipe is replaced by the per-checkpoint evaluation below).
TASKS="$TASKS" EPISODES=20 IMAGE_SIZE=64 POLICY_IMAGE_SIZE=32 BATCH_SIZE=16 STEPS=3000 SAVE_FREQ=1000 \
  EVAL_EPISODES=0 OUT="$OUT" SKIP_EVAL=1 bash "$ROOT/recipes/detach_metaworld.sh"

CHECKPOINT="$OUT/train/checkpoints/001000/pretrained_model"
"$ROOT/.venv/bin/lerobot-eval" --policy.path="$CHECKPOINT" --env.type=metaworld --env.task=drawer-close-v3 \
  --eval.n_episodes=3 --eval.batch_size=1 --policy.device=cpu --seed=1000 --output_dir="$OUT/eval_drawer_close"
"$ROOT/.venv/bin/lerobot-eval" --policy.path="$CHECKPOINT" --env.type=metaworld \
  --env.task=button-press-topdown-v3,reach-v3 --eval.n_episodes=2 --eval.batch_size=1 --policy.device=cpu \
  --seed=1000 --output_dir="$OUT/eval_others"
for info in "$OUT"/eval_*/eval_info.json; do "$ROOT/.venv/bin/python" "$ROOT/recipes/print_success.py" "$info"; done
