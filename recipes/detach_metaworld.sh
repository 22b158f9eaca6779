#!/usr/bin/env bash
# `make demo`: record Meta-World scripted-expert demos in the real MuJoCo simulator, train detach on them with
# lerobot-train, evaluate the checkpoint with lerobot-eval in the simulator and print the success rate lerobot-eval
# computed. The default is small enough to finish in about 10 minutes on a 2-core CPU: two tasks, the 39-d
# Meta-World state (nothing is rendered; OBS=pixels uses the 64 px camera and the 4-d hand state instead), a small
# detach (3 x 128 target MLP, WIN + one refinement step), evaluated in this package's --env.type=mw_multitask.
# EVAL_ENV=metaworld evaluates in LeRobot's own --env.type=metaworld (pixels only; its 480x480 frames make each
# failing episode take minutes on a CPU). DATA=<dir> reuses a recording. Sizes are environment variables.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${BIN:-${VENV:-$ROOT/.venv}/bin}"  # VENV=.venv07: the LeRobot 0.7 venv of the set-up
# Experiment tracking off: --wandb.enable=false on LeRobot 0.4.4, --trackio.enable=false on 0.7.
TRACKING_OFF="$("$BIN/python" -c 'from lerobot_hyper.lerobot_compat import tracking_disabled_flags as f; print(*f())')"
TASKS="${TASKS:-drawer-close-v3,button-press-topdown-v3}"
OBS="${OBS:-state}"
EPISODES="${EPISODES:-20}"
STEPS="${STEPS:-1000}"
BATCH_SIZE="${BATCH_SIZE:-64}"
LR="${LR:-1e-3}"
EVAL_EPISODES="${EVAL_EPISODES:-10}"
EVAL_ENV="${EVAL_ENV:-mw_multitask}"
SEED="${SEED:-1000}"
IMAGE_SIZE="${IMAGE_SIZE:-64}"
OUT="${OUT:-$ROOT/outputs/detach_metaworld_$(date +%Y%m%d_%H%M%S)}"
DATA="${DATA:-$OUT/data}"
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"

case "$OBS" in
  state) RECORD_ARGS=(--obs_type=agent_pos --full_state=true); ENV_ARGS=(--env.obs_type=agent_pos --env.full_state=true);;
  pixels) RECORD_ARGS=(--image_size="$IMAGE_SIZE" --num_workers=2); ENV_ARGS=(--env.observation_size="$IMAGE_SIZE");;
  *) echo "OBS=$OBS: expected state or pixels" >&2; exit 2;;
esac
case "$EVAL_ENV" in
  mw_multitask) ;;
  metaworld) [ "$OBS" = pixels ] || { echo "EVAL_ENV=metaworld needs OBS=pixels (LeRobot's env renders)" >&2; exit 2; }
             ENV_ARGS=();;
  *) echo "EVAL_ENV=$EVAL_ENV: expected mw_multitask or metaworld" >&2; exit 2;;
esac

if [ -d "$DATA" ]; then
  echo "== 1/3 record: reusing $DATA"
else
  echo "== 1/3 record: $EPISODES expert episodes per task of $TASKS ($OBS) -> $DATA"
  "$BIN/lerobot-hyper-record" --env.task="$TASKS" --episodes_per_task="$EPISODES" "${RECORD_ARGS[@]}" \
    --dataset.root="$DATA" --dataset.repo_id=local/detach_metaworld --seed=0
fi

echo "== 2/3 train: lerobot-train --policy.type=detach, $STEPS steps"
"$BIN/lerobot-train" --policy.type=detach --dataset.repo_id=local/detach_metaworld --dataset.root="$DATA" \
  --policy.text_encoder=minilm --policy.device=cpu --policy.push_to_hub=false --policy.image_size=32 \
  --policy.chunk_size=1 --policy.n_action_steps=1 --policy.target_hidden_dim=128 \
  --policy.target_num_hidden_layers=3 --policy.token_dim=64 --policy.win_num_layers=2 \
  --policy.num_refinement_steps=1 --policy.optimizer_lr="$LR" --policy.scheduler_decay_steps="$STEPS" \
  --batch_size="$BATCH_SIZE" --steps="$STEPS" --save_freq="$STEPS" --log_freq=100 --num_workers=1 \
  --seed="$SEED" $TRACKING_OFF --output_dir="$OUT/train"

echo "== 3/3 evaluate: lerobot-eval --env.type=$EVAL_ENV, $EVAL_EPISODES episodes per task"
"$BIN/lerobot-eval" --policy.path="$OUT/train/checkpoints/last/pretrained_model" --env.type="$EVAL_ENV" \
  --env.task="$TASKS" "${ENV_ARGS[@]}" --eval.n_episodes="$EVAL_EPISODES" \
  --eval.batch_size="$(( EVAL_EPISODES < 10 ? EVAL_EPISODES : 10 ))" --policy.device=cpu --seed="$SEED" \
  --output_dir="$OUT/eval"

"$BIN/python" "$ROOT/recipes/print_success.py" "$OUT/eval/eval_info.json"
