#!/usr/bin/env bash
# DeTaCH against its ablations and a monolithic baseline on Meta-World MT10 (the paper's Tables 2 and 6 at CPU size):
# scripted-expert demos of the 10 MT10 tasks, every method trained by lerobot-train at equal data, steps, batch,
# optimiser and schedule, each seed evaluated by lerobot-eval --env.type=mw_multitask --env.task=MT10.
#
# Methods (METHODS, space separated; each one run per seed of its SEEDS_<method> or SEEDS):
#   detach_t3   detach, WIN + T=3 refinement steps (the paper's default)
#   detach_t1   detach, WIN + T=1
#   win_only    detach, WIN only (T=0; the paper's "w/ WIN only")
#   no_win      detach, learned shared initial weights + T=3 (the paper's "w/o WIN")
#   hyperzero   HyperZero-style direct MLP generator
#   monolithic  one shared MLP of the same width and depth on [observation features ; pooled instruction embedding]
#   act         LeRobot's ACT on the observation alone (no language: the floor), 128-d
# OBS=state (default): the 39-d Meta-World state (+ the 4-d hand state), nothing rendered; OBS=pixels: the 64 px agent
# view + the 4-d state.
#
# Resumable: each (method, seed) trains in $OUT/train/<method>/seed<k> ($OUT/train_paraphrase_trained/... with
# TRAIN_PARAPHRASES); a rerun resumes an unfinished run from its last checkpoint (lerobot-train --resume=true), skips
# finished ones, and evaluates only runs without a result. Each run's eval_info.json is copied to
# $RESULTS/<method>/seed<k>/. The table: python recipes/detach_results.py $RESULTS
#
# DRY_RUN=1 prints the commands instead of running them. Tiny run (tests/recipes/test_recipes_sim.py): METHODS="detach_t1 monolithic" SEEDS=1 DEMOS=1 STEPS=4 EVAL_EPISODES=1 \
#   TASKS=reach-v3,push-v3 SMALL=1 OUT=<dir> RESULTS=<dir> bash recipes/detach_mt10.sh
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
BIN="${BIN:-$ROOT/.venv/bin}"
# Experiment tracking off: --wandb.enable=false on LeRobot 0.4.4, --trackio.enable=false on 0.7.
TRACKING_OFF="$("$BIN/python" -c 'from lerobot_hyper.lerobot_compat import tracking_disabled_flags as f; print(*f())')"
TASKS="${TASKS:-MT10}"
OBS="${OBS:-state}"
DEMOS="${DEMOS:-50}"
STEPS="${STEPS:-3000}"
BATCH_SIZE="${BATCH_SIZE:-256}"
LR="${LR:-1e-3}"
EVAL_EPISODES="${EVAL_EPISODES:-20}"
# EPISODE_LENGTH: lerobot-eval's step limit per episode (empty: Meta-World's 500). A failing episode runs to the
# limit, which makes a rendered evaluation costly; the experts' demos end within 100 steps.
EPISODE_LENGTH="${EPISODE_LENGTH:-}"
METHODS="${METHODS:-detach_t3 detach_t1 win_only no_win hyperzero monolithic act}"
SEEDS="${SEEDS:-1000 1001}"
OUT="${OUT:-$ROOT/outputs/detach_mt10_$OBS}"
# TRAIN_PARAPHRASES=metaworld: train the language-conditioned methods with each sample's instruction replaced by
# one of its task's training paraphrases (--policy.train_paraphrases, the paper's Table 4 protocol), at most
# PARAPHRASES_PER_BATCH distinct ones per instruction and batch (--policy.train_paraphrases_per_batch; empty: a
# draw per sample, as the paper, about 10x detach's step time here: bench/bench_paraphrase_training.py), into runs
# and results of their own (_paraphrase_trained).
TRAIN_PARAPHRASES="${TRAIN_PARAPHRASES:-}"
PARAPHRASES_PER_BATCH="${PARAPHRASES_PER_BATCH-2}"
TRAINED="$([ -z "$TRAIN_PARAPHRASES" ] || echo _paraphrase_trained)"
# INSTRUCTIONS=unseen_paraphrase: evaluate with each episode's instruction replaced by one of its task's unseen
# paraphrases (--env.instruction_type; Table 4's robustness), into results and eval folders of their own.
INSTRUCTIONS="${INSTRUCTIONS:-original}"
SUFFIX="$TRAINED$([ "$INSTRUCTIONS" = original ] || echo "_$INSTRUCTIONS")"
RESULTS="${RESULTS:-$ROOT/docs/results/detach_mt10_$OBS$SUFFIX}"
# CURVE_SEEDS="1001": those seeds' runs also evaluate every checkpoint they saved (every STEPS/3 steps, the last
# included) into $RESULTS/<method>/seed<k>/learning_curve/step<N>/, the learning curve the printer tabulates.
CURVE_SEEDS="${CURVE_SEEDS:-}"
NUM_WORKERS="${NUM_WORKERS:-1}"
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
run() { if [ "${DRY_RUN:-0}" = 1 ]; then printf '%q ' "$@"; echo; else "$@"; fi; }

case "$OBS" in
  state) RECORD_ARGS=(--obs_type=agent_pos --full_state=true); ENV_ARGS=(--env.obs_type=agent_pos --env.full_state=true);;
  pixels) RECORD_ARGS=(--image_size=64 --num_workers=2); ENV_ARGS=(--env.observation_size=64);;
  *) echo "OBS=$OBS: expected state or pixels" >&2; exit 2;;
esac
[ -z "$EPISODE_LENGTH" ] || ENV_ARGS+=(--env.episode_length="$EPISODE_LENGTH")

# The CPU-sized detach: a 3 x 128 target MLP (no action chunking, as the paper's clean protocol), 64-d tokens, a
# 2-layer WIN, 4 heads, the offline MiniLM text encoder.
DETACH=(--policy.type=detach --policy.text_encoder=minilm --policy.chunk_size=1 --policy.n_action_steps=1
  --policy.target_hidden_dim=128 --policy.target_num_hidden_layers=3 --policy.token_dim=64 --policy.win_num_layers=2
  --policy.image_size=64)
if [ "${SMALL:-0}" = 1 ]; then
  DETACH=(--policy.type=detach --policy.text_encoder=minilm --policy.chunk_size=1 --policy.n_action_steps=1
    --policy.target_hidden_dim=16 --policy.target_num_hidden_layers=1 --policy.token_dim=16 --policy.win_num_layers=1
    --policy.image_size=32)
fi
if [ -n "$TRAIN_PARAPHRASES" ]; then
  DETACH+=(--policy.train_paraphrases="$TRAIN_PARAPHRASES")
  [ -z "$PARAPHRASES_PER_BATCH" ] || DETACH+=(--policy.train_paraphrases_per_batch="$PARAPHRASES_PER_BATCH")
fi
method_args() {
  case "$1" in
    detach_t3) echo "${DETACH[*]} --policy.num_refinement_steps=3";;
    detach_t1) echo "${DETACH[*]} --policy.num_refinement_steps=1";;
    win_only) echo "${DETACH[*]} --policy.num_refinement_steps=0";;
    no_win) echo "${DETACH[*]} --policy.use_win=false --policy.num_refinement_steps=3";;
    hyperzero) echo "${DETACH[*]} --policy.hypernetwork=hyperzero --policy.num_refinement_steps=0";;
    monolithic) echo "${DETACH[*]} --policy.hypernetwork=monolithic";;
    # ACT at a CPU size (LeRobot's defaults are a 51M-parameter model): 128-d, 4 heads, feed-forward 512. Its
    # ResNet-18 (pixels) starts from scratch like detach's: nothing is downloaded, the trunks start equal.
    act)
      if [ -n "$TRAIN_PARAPHRASES" ]; then
        echo "METHODS: act reads no instruction; TRAIN_PARAPHRASES trains the language-conditioned methods" >&2
        return 2
      fi
      echo "--policy.type=act --policy.chunk_size=1 --policy.n_action_steps=1 --policy.dim_model=128
      --policy.n_heads=4 --policy.dim_feedforward=512 --policy.pretrained_backbone_weights=null";;
    *) echo "unknown method '$1' (METHODS)" >&2; return 2;;
  esac
}
for method in $METHODS; do method_args "$method" >/dev/null; done  # a bad METHODS entry fails before any run
# One optimiser and schedule for every method (not each policy's preset): AdamW, cosine decay over the run's steps.
OPTIM=(--use_policy_training_preset=false --optimizer.type=adamw --optimizer.lr="$LR" --optimizer.weight_decay=1e-4
  --optimizer.grad_clip_norm=10 --scheduler.type=cosine_decay_with_warmup --scheduler.num_warmup_steps=0
  --scheduler.num_decay_steps="$STEPS" --scheduler.peak_lr="$LR" --scheduler.decay_lr=1e-6)

# Evaluated task by task (each task its own group in eval_info.json), in the split's order.
TASK_LIST="$("$BIN/python" -c "from lerobot_hyper_envs.metaworld.splits import resolve_tasks; print(','.join(resolve_tasks('$TASKS')))")"
DATA="$OUT/data"
if [ ! -f "$DATA/meta/info.json" ]; then
  echo "== record $DEMOS scripted-expert demos per task of $TASKS ($OBS)"
  run "$BIN/lerobot-hyper-record" --env.task="$TASKS" --episodes_per_task="$DEMOS" "${RECORD_ARGS[@]}" \
    --dataset.root="$DATA" --dataset.repo_id=local/detach_mt10 --seed=0
fi

# evaluate <policy path> <result folder> <lerobot-eval output folder> <seed>: lerobot-eval on the tasks, its
# eval_info.json copied to the result folder; skipped where that result exists. An output folder already holding
# an evaluation newer than the policy (the last checkpoint's, evaluated as the run's result) is copied, not rerun.
evaluate() {
  if [ -f "$2/eval_info.json" ]; then
    echo "   evaluated: $2/eval_info.json"
    return
  fi
  if [ "$3/eval_info.json" -nt "$1" ]; then
    echo "   lerobot-eval output of $1 reused: $3/eval_info.json"
  else
    echo "== lerobot-eval of $1 on $TASKS, $EVAL_EPISODES episodes per task"
    run "$BIN/lerobot-eval" --policy.path="$1" --env.type=mw_multitask --env.task="$TASK_LIST" "${ENV_ARGS[@]}" \
      --eval.n_episodes="$EVAL_EPISODES" --env.instruction_type="$INSTRUCTIONS" \
      --eval.batch_size="$(( EVAL_EPISODES < 10 ? EVAL_EPISODES : 10 ))" --policy.device=cpu --seed="$4" \
      --output_dir="$3"
  fi
  run mkdir -p "$2"
  run cp "$3/eval_info.json" "$2/eval_info.json"
}

finished_step() {  # a run directory -> the step of its last checkpoint (0 if none)
  local state="$1/checkpoints/last/training_state/training_step.json"
  [ -f "$state" ] && "$BIN/python" -c "import json; print(json.load(open('$state'))['step'])" || echo 0
}

for method in $METHODS; do
  seeds_var="SEEDS_$method"
  for seed in ${!seeds_var:-$SEEDS}; do
    run="$OUT/train$TRAINED/$method/seed$seed"
    done_step="$(finished_step "$run")"
    if [ "$done_step" -ge "$STEPS" ]; then
      echo "== $method seed $seed: trained ($done_step steps)"
    elif [ "$done_step" -gt 0 ]; then
      echo "== $method seed $seed: resume from step $done_step"
      run "$BIN/lerobot-train" --config_path="$run/checkpoints/last/pretrained_model/train_config.json" --resume=true
    else
      echo "== $method seed $seed: train $STEPS steps"
      run rm -rf "$run"  # a run interrupted before its first checkpoint left nothing to resume
      # shellcheck disable=SC2046
      run "$BIN/lerobot-train" $(method_args "$method") "${OPTIM[@]}" --policy.device=cpu --policy.push_to_hub=false \
        --dataset.repo_id=local/detach_mt10 --dataset.root="$DATA" --batch_size="$BATCH_SIZE" --steps="$STEPS" \
        --save_freq="$(( (STEPS + 2) / 3 ))" --log_freq=100 --num_workers="$NUM_WORKERS" --seed="$seed" \
        $TRACKING_OFF --output_dir="$run"
    fi
    final_eval="$OUT/eval$SUFFIX/$method/seed$seed"
    evaluate "$run/checkpoints/last/pretrained_model" "$RESULTS/$method/seed$seed" "$final_eval" "$seed"
    case " $CURVE_SEEDS " in
      *" $seed "*)
        for checkpoint in "$run"/checkpoints/[0-9]*; do
          [ -d "$checkpoint" ] || continue  # no checkpoint yet (DRY_RUN)
          step=$(( 10#$(basename "$checkpoint") ))
          eval_dir="$final_eval/step$step"
          [ "$checkpoint" -ef "$run/checkpoints/last" ] && eval_dir="$final_eval"
          evaluate "$checkpoint/pretrained_model" "$RESULTS/$method/seed$seed/learning_curve/step$step" \
            "$eval_dir" "$seed"
        done;;
    esac
  done
done
run "$BIN/python" "$ROOT/recipes/detach_results.py" "$RESULTS"
