#!/usr/bin/env bash
# Hyper-LoRA domain adaptation on Meta-World: the paper's protocol (§4.1, Appendix 5.2, 5.3) at a size a CPU trains.
#
#   source domain  reaching, pushing, picking and opening tasks: each base (BASES: detach, LeRobot's ACT) is
#                  pretrained there on scripted-expert demos;
#   target domain  pressing buttons and handles, closing: motions the bases never saw. Demos are recorded for the
#                  target training tasks only. The held-out tasks' instructions recombine words of training
#                  instructions ("Bypass a wall and press a button from the top": "... press a button" + "... from
#                  the top"; "Pull a handle up sideways"; "Push and close a drawer"), as the paper holds out object
#                  pairs and the middle drawer between the top and bottom ones (its Table 1).
#
# Methods (METHODS): pretrained (the frozen base, no adapter), mt_lora_matched (MT-LoRA at the rank whose trainable
# parameters match hyper_lora_tf's within 10 %, computed on the real models and printed), mt_lora_r48 (the paper's
# rank), hyper_lora_mlp, hyper_lora_tf, hyper_lora_tf_dropout (MLP or Transformer context encoder, dropout 0.1 on the
# context embedding). Every adapter trains with lerobot-train for the same steps, batch, optimiser (Octo's AdamW)
# and schedule (cosine over ADAPT_STEPS); with TRAIN_ACTION_HEAD=1 the base's action head trains along (the paper
# also trains Octo's diffusion head). Every success rate comes from lerobot-eval --env.type=mw_multitask, task by
# task, on three splits: train_tasks (the target training tasks), heldout_tasks (zero-shot), and
# train_tasks_paraphrased (the training tasks under their unseen paraphrases, --env.instruction_type=unseen_paraphrase).
# Learning curve: the CURVE_SEED run of every adapter saves a checkpoint every CURVE_EVERY steps, each evaluated on
# the training tasks.
#
# OBS=state (default): the 39-d Meta-World state + the 4-d hand state, nothing rendered; OBS=pixels: the 64 px agent
# view + the 4-d state (the smaller pixel table: METHODS="pretrained <the two best adapters>", SEEDS of two).
#
# Resumable: every run trains in $OUT/<base>/train/..., resumes from its last checkpoint and is skipped once
# trained; every evaluation is skipped once its result is in $RESULTS. Results (committed):
#   $RESULTS/<base>/<method>/seed<k>/<split>/eval_info.json         lerobot-eval's raw output
#   $RESULTS/<base>/<method>/seed<k>/trainable_parameters.json     counted on the checkpoint
#   $RESULTS/<base>/<method>/seed<CURVE_SEED>/learning_curve/step<N>/eval_info.json
#   $RESULTS/<base>/parameter_match.json                            MT-LoRA's matched rank and both counts
# The tables and the learning-curve plot: python recipes/hyper_lora_results.py $RESULTS --plot_dir $RESULTS
#
# DRY_RUN=1 prints the commands instead of running them. Tiny run (tests/recipes/test_recipes_sim.py):
#   BASES=detach SMALL=1 SOURCE_TASKS=reach-v3 TARGET_TRAIN_TASKS=drawer-close-v3,button-press-v3 \
#   TARGET_HELDOUT_TASKS=window-close-v3 SOURCE_EPISODES=1 TARGET_EPISODES=1 BASE_STEPS=4 ADAPT_STEPS=4 \
#   CURVE_EVERY=2 EVAL_EPISODES=2 SEEDS=1000 METHODS="pretrained mt_lora_matched hyper_lora_tf" OUT=<dir> \
#   RESULTS=<dir> bash recipes/hyper_lora_domain_adaptation.sh
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${BIN:-${VENV:-$ROOT/.venv}/bin}"  # VENV=.venv07: the LeRobot 0.7 venv of the set-up
# shellcheck source=recipes/hyper_lora_runs.sh
source "$ROOT/recipes/hyper_lora_runs.sh"
BASES="${BASES:-detach act}"
OBS="${OBS:-state}"
SOURCE_TASKS="${SOURCE_TASKS:-reach-v3,push-v3,pick-place-v3,door-open-v3,drawer-open-v3,window-open-v3}"
DEFAULT_TARGET_TRAIN="button-press-v3,button-press-topdown-v3,button-press-wall-v3,handle-press-v3"
TARGET_TRAIN_TASKS="${TARGET_TRAIN_TASKS:-$DEFAULT_TARGET_TRAIN,handle-press-side-v3,handle-pull-v3,window-close-v3,door-close-v3}"
TARGET_HELDOUT_TASKS="${TARGET_HELDOUT_TASKS:-button-press-topdown-wall-v3,handle-pull-side-v3,drawer-close-v3}"
SOURCE_EPISODES="${SOURCE_EPISODES:-50}"
TARGET_EPISODES="${TARGET_EPISODES:-20}"
BASE_STEPS="${BASE_STEPS:-5000}"
BASE_BATCH_SIZE="${BASE_BATCH_SIZE:-256}"
BASE_LR="${BASE_LR:-1e-3}"
ADAPT_STEPS="${ADAPT_STEPS:-3000}"
BATCH_SIZE="${BATCH_SIZE:-32}"               # the paper's batch
ADAPT_LR="${ADAPT_LR:-3e-4}"                 # Octo's fine-tuning peak rate
ADAPT_WARMUP="${ADAPT_WARMUP:-$(( ADAPT_STEPS / 50 ))}"  # Octo's 2k of 100k steps
CURVE_EVERY="${CURVE_EVERY:-$(( ADAPT_STEPS / 6 ))}"
EVAL_EPISODES="${EVAL_EPISODES:-20}"
METHODS="${METHODS:-pretrained mt_lora_matched mt_lora_r48 hyper_lora_mlp hyper_lora_tf hyper_lora_tf_dropout}"
SEEDS="${SEEDS:-1000 1001 1002}"
CURVE_SEED="${CURVE_SEED:-${SEEDS%% *}}"
TRAIN_ACTION_HEAD="${TRAIN_ACTION_HEAD:-1}"
TEXT_ENCODER="${TEXT_ENCODER:-minilm}"       # offline all-MiniLM-L6-v2; the paper-faithful choice is T5
NUM_WORKERS="${NUM_WORKERS:-1}"
case "$OBS" in
  state) RECORD_ARGS=(--obs_type=agent_pos --full_state=true); ENV_ARGS=(--env.obs_type=agent_pos --env.full_state=true)
         SUFFIX="";;
  pixels) RECORD_ARGS=(--image_size=64 --num_workers=2); ENV_ARGS=(--env.observation_size=64); SUFFIX="_pixels";;
  *) echo "OBS=$OBS: expected state or pixels" >&2; exit 2;;
esac
OUT="${OUT:-$ROOT/outputs/hyper_lora_da$SUFFIX}"
RESULTS="${RESULTS:-$ROOT/docs/results/hyper_lora_da$SUFFIX}"
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"

base_args() {  # base type -> its lerobot-train policy arguments (no action chunking, as the MT10 comparison)
  case "$1:${SMALL:-0}" in
    detach:0) echo "--policy.type=detach --policy.text_encoder=$TEXT_ENCODER --policy.image_size=64
      --policy.target_hidden_dim=128 --policy.target_num_hidden_layers=3 --policy.token_dim=64
      --policy.win_num_layers=2 --policy.num_refinement_steps=1";;
    detach:1) echo "--policy.type=detach --policy.text_encoder=$TEXT_ENCODER --policy.image_size=32
      --policy.target_hidden_dim=16 --policy.target_num_hidden_layers=1 --policy.token_dim=16
      --policy.win_num_layers=1 --policy.num_refinement_steps=1";;
    act:0) echo "--policy.type=act --policy.pretrained_backbone_weights=null --policy.dim_model=128
      --policy.dim_feedforward=512 --policy.n_heads=4";;
    act:1) echo "--policy.type=act --policy.pretrained_backbone_weights=null --policy.dim_model=16
      --policy.dim_feedforward=32 --policy.n_heads=2 --policy.n_encoder_layers=1 --policy.n_vae_encoder_layers=1";;
    *) echo "BASES: unknown base '$1' (expected detach or act)" >&2; return 2;;
  esac
  echo "--policy.chunk_size=1 --policy.n_action_steps=1"
}
check_methods
for base in $BASES; do base_args "$base" >/dev/null; done

# Each task its own group in eval_info.json, in the split's order.
{ read -r TRAIN_LIST; read -r HELDOUT_LIST; } < <("$BIN/python" -c "import sys
from lerobot_hyper_envs.metaworld.splits import resolve_tasks
for spec in sys.argv[1:]: print(','.join(resolve_tasks(spec)))" "$TARGET_TRAIN_TASKS" "$TARGET_HELDOUT_TASKS")
declare -A SPLIT_TASKS=([train_tasks]="$TRAIN_LIST" [heldout_tasks]="$HELDOUT_LIST" [train_tasks_paraphrased]="$TRAIN_LIST")
declare -A SPLIT_ARGS=([train_tasks]="" [heldout_tasks]="" [train_tasks_paraphrased]="--env.instruction_type=unseen_paraphrase")
SPLITS=(train_tasks heldout_tasks train_tasks_paraphrased)

evaluate() {  # name, checkpoint, seed, results dir, eval dir, split
  local tasks="${SPLIT_TASKS[$6]}" batch=$(( EVAL_EPISODES < 20 ? EVAL_EPISODES : 20 ))
  # shellcheck disable=SC2086  # SPLIT_ARGS holds zero or one argument
  eval_run "$1 $6" "$4/eval_info.json" "$5" --policy.path="$2" --env.type=mw_multitask --env.task="$tasks" \
    "${ENV_ARGS[@]}" ${SPLIT_ARGS[$6]} --eval.n_episodes="$EVAL_EPISODES" --eval.batch_size="$batch" \
    --policy.device=cpu --seed="$3"
}

echo "== record scripted-expert demos ($OBS): source $SOURCE_TASKS, target training tasks $TARGET_TRAIN_TASKS"
record_once "$OUT/data/source" "$BIN/lerobot-hyper-record" --env.task="$SOURCE_TASKS" \
  --episodes_per_task="$SOURCE_EPISODES" "${RECORD_ARGS[@]}" --dataset.repo_id=local/mw_source --seed=0
record_once "$OUT/data/target" "$BIN/lerobot-hyper-record" --env.task="$TARGET_TRAIN_TASKS" \
  --episodes_per_task="$TARGET_EPISODES" "${RECORD_ARGS[@]}" --dataset.repo_id=local/mw_target --seed=0

COMMON=(--policy.device=cpu --policy.push_to_hub=false --log_freq=100 --num_workers="$NUM_WORKERS"
  "${TRACKING_OFF[@]}")
# The base: AdamW and a cosine decay over its own steps, whatever the policy's preset.
BASE_OPTIM=(--use_policy_training_preset=false --optimizer.type=adamw --optimizer.lr="$BASE_LR"
  --optimizer.weight_decay=1e-4 --optimizer.grad_clip_norm=10 --scheduler.type=cosine_decay_with_warmup
  --scheduler.num_warmup_steps=0 --scheduler.num_decay_steps="$BASE_STEPS" --scheduler.peak_lr="$BASE_LR"
  --scheduler.decay_lr=1e-6)
ADAPT_TRAIN_ARGS=("${COMMON[@]}" --dataset.repo_id=local/mw_target --dataset.root="$OUT/data/target"
  --batch_size="$BATCH_SIZE")

for base in $BASES; do
  train_dir="$OUT/$base/train" eval_dir="$OUT/$base/eval" results="$RESULTS/$base"
  # shellcheck disable=SC2046  # base_args prints several arguments
  train_run "$base base, pretrained on the source tasks" "$train_dir/base" "$BASE_STEPS" $(base_args "$base") \
    "${BASE_OPTIM[@]}" "${COMMON[@]}" --dataset.repo_id=local/mw_source --dataset.root="$OUT/data/source" \
    --batch_size="$BASE_BATCH_SIZE" --save_freq="$(( (BASE_STEPS + 3) / 4 ))" --seed="$CURVE_SEED"
  adapt_and_evaluate "$base" "$train_dir/base/checkpoints/last/pretrained_model" --type="$base" "$train_dir" \
    "$eval_dir" "$results"
done
run "$BIN/python" "$ROOT/recipes/hyper_lora_results.py" "$RESULTS" --plot_dir="$RESULTS"
