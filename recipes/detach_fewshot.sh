#!/usr/bin/env bash
# Few-shot adaptation (the paper's Table 3 at CPU size): the MT10 checkpoints of recipes/detach_mt10.sh adapted with
# lerobot-hyper-adapt to 5 Meta-World tasks outside MT10 from K=3 scripted-expert demos each, ADAPT_STEPS steps,
# then evaluated by lerobot-eval --env.type=mw_multitask on those 5 tasks. Methods (per MT10 seed):
#   detach_adapted      detach's generated weights for the new instruction, tuned on its demos (Algorithm 2)
#   detach_zero_shot    detach's generated weights, untuned
#   detach_scratch      the same target MLP from a fresh initialisation, trained on the demos
#   monolithic_adapted  the monolithic baseline's MLP (all its weights), fine-tuned on the same demos
# Each adaptation adds one instruction to the checkpoint (the next task starts from the previous task's output,
# whose hypernetwork is unchanged), so one lerobot-eval reports all 5 tasks. Resumable: finished adaptations and
# results are skipped. Each seed's eval_info.json goes to $RESULTS/<method>/seed<k>/.
#
# Tiny run: TASKS=button-press-v3 K_SHOT=1 ADAPT_STEPS=2 EVAL_EPISODES=1 SEEDS=1000 MT10_OUT=<a tiny MT10 run>
#   OUT=<dir> RESULTS=<dir> bash recipes/detach_fewshot.sh
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${BIN:-$ROOT/.venv/bin}"
TASKS="${TASKS:-button-press-v3,door-close-v3,reach-wall-v3,push-wall-v3,peg-unplug-side-v3}"
K_SHOT="${K_SHOT:-3}"
ADAPT_STEPS="${ADAPT_STEPS:-1000}"
BATCH_SIZE="${BATCH_SIZE:-32}"
LR="${LR:-1e-3}"
EVAL_EPISODES="${EVAL_EPISODES:-20}"
SEEDS="${SEEDS:-1000 1001 1002}"
DETACH="${DETACH:-detach_t1}"            # which MT10 detach variant is adapted
MT10_OUT="${MT10_OUT:-$ROOT/outputs/detach_mt10_state}"
OUT="${OUT:-$ROOT/outputs/detach_fewshot_state}"
RESULTS="${RESULTS:-$ROOT/docs/results/detach_fewshot_state}"
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
run() { if [ "${DRY_RUN:-0}" = 1 ]; then printf '%q ' "$@"; echo; else "$@"; fi; }

DATA="$OUT/data"
if [ ! -f "$DATA/meta/info.json" ]; then
  echo "== record $K_SHOT scripted-expert demos per task of $TASKS (state)"
  run "$BIN/lerobot-hyper-record" --env.task="$TASKS" --episodes_per_task="$K_SHOT" --obs_type=agent_pos \
    --full_state=true --dataset.root="$DATA" --dataset.repo_id=local/detach_fewshot --seed=1
fi
IFS=, read -ra TASK_LIST <<< "$TASKS"

episodes_of() {  # task index -> its demos' episode indices (recorded task by task)
  "$BIN/python" -c "print([$1 * $K_SHOT + k for k in range($K_SHOT)])"
}

adapt_all() {  # checkpoint output_dir seed initial_weights -> the checkpoint with every task adapted
  local checkpoint="$1" out="$2" seed="$3" initial="$4"
  for index in "${!TASK_LIST[@]}"; do
    local step="$out/${TASK_LIST[$index]}"
    if [ ! -f "$step/pretrained_model/model.safetensors" ]; then
      run "$BIN/lerobot-hyper-adapt" --policy.path="$checkpoint" --dataset.repo_id=local/detach_fewshot \
        --dataset.root="$DATA" --dataset.episodes="$(episodes_of "$index")" --steps="$ADAPT_STEPS" \
        --batch_size="$BATCH_SIZE" --optimizer.lr="$LR" --seed="$seed" --initial_weights="$initial" --output_dir="$step"
    fi
    checkpoint="$step/pretrained_model"
  done
  ADAPTED="$checkpoint"
}

evaluate() {  # checkpoint method seed
  local result="$RESULTS/$2/seed$3/eval_info.json"
  if [ -f "$result" ]; then echo "   evaluated: $result"; return; fi
  run "$BIN/lerobot-eval" --policy.path="$1" --env.type=mw_multitask --env.task="$TASKS" --env.obs_type=agent_pos \
    --env.full_state=true --eval.n_episodes="$EVAL_EPISODES" --eval.batch_size="$(( EVAL_EPISODES < 10 ? EVAL_EPISODES : 10 ))" \
    --policy.device=cpu --seed="$3" --output_dir="$OUT/eval/$2/seed$3"
  run mkdir -p "$(dirname "$result")"
  run cp "$OUT/eval/$2/seed$3/eval_info.json" "$result"
}

for seed in $SEEDS; do
  detach="$MT10_OUT/train/$DETACH/seed$seed/checkpoints/last/pretrained_model"
  monolithic="$MT10_OUT/train/monolithic/seed$seed/checkpoints/last/pretrained_model"
  echo "== seed $seed: $DETACH and monolithic from $MT10_OUT"
  evaluate "$detach" detach_zero_shot "$seed"
  adapt_all "$detach" "$OUT/adapt/detach_adapted/seed$seed" "$seed" generated
  evaluate "$ADAPTED" detach_adapted "$seed"
  adapt_all "$detach" "$OUT/adapt/detach_scratch/seed$seed" "$seed" scratch
  evaluate "$ADAPTED" detach_scratch "$seed"
  adapt_all "$monolithic" "$OUT/adapt/monolithic_adapted/seed$seed" "$seed" generated
  evaluate "$ADAPTED" monolithic_adapted "$seed"
done
run "$BIN/python" "$ROOT/recipes/detach_results.py" "$RESULTS"
