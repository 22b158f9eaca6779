# The adaptation runs of the Hyper-LoRA recipes (hyper_lora_domain_adaptation.sh, hyper_lora_simpler.sh), which
# source this file. DRY_RUN=1 prints each command instead of running it.
#
# A run directory is lerobot-train's --output_dir. `train_run` trains it, resumes it from its last checkpoint
# (lerobot-train --resume=true) or leaves it alone once its last checkpoint is at the requested step; `eval_run`
# runs lerobot-eval unless the result it would copy into the results tree is there, then copies eval_info.json
# there. `adapt_and_evaluate` runs every method and seed of a recipe on one base.

# Experiment tracking off: --wandb.enable=false on LeRobot 0.4.4, --trackio.enable=false on 0.7 (needs $BIN).
read -r -a TRACKING_OFF <<< "$("$BIN/python" -c 'from lerobot_hyper.lerobot_compat import tracking_disabled_flags as f; print(*f())')"

run() { if [ "${DRY_RUN:-0}" = 1 ]; then printf '%q ' "$@"; echo; else "$@"; fi; }

finished_step() {  # run directory -> the step of its last checkpoint (0 if none)
  local state="$1/checkpoints/last/training_state/training_step.json"
  if [ -f "$state" ]; then "$BIN/python" -c "import json, sys; print(json.load(open(sys.argv[1]))['step'])" "$state"
  else echo 0; fi
}

checkpoint_dir() {  # run directory, total steps, step -> lerobot-train's checkpoint folder of that step
  local digits=$(( ${#2} > 6 ? ${#2} : 6 ))
  printf '%s/checkpoints/%0*d/pretrained_model' "$1" "$digits" "$3"
}

train_run() {  # name, run directory, steps, lerobot-train arguments...
  local name="$1" dir="$2" steps="$3" done_step; shift 3
  done_step="$(finished_step "$dir")"
  if [ "$done_step" -ge "$steps" ]; then
    echo "== $name: trained ($done_step steps)"
  elif [ "$done_step" -gt 0 ]; then
    echo "== $name: resume from step $done_step of $steps"
    run "$BIN/lerobot-train" --config_path="$dir/checkpoints/last/pretrained_model/train_config.json" --resume=true \
      --output_dir="$dir"
  else
    echo "== $name: train $steps steps"
    run rm -rf "$dir"  # a run interrupted before its first checkpoint left nothing to resume
    run "$BIN/lerobot-train" "$@" --steps="$steps" --output_dir="$dir"
  fi
  [ "${DRY_RUN:-0}" = 1 ] && return
  done_step="$(finished_step "$dir")"
  if [ "$done_step" -lt "$steps" ]; then
    echo "$name: $dir stopped at step $done_step, expected $steps (a run started with other steps resumes to" \
      "those: remove it or set the steps it was started with)" >&2
    return 1
  fi
}

eval_run() {  # name, result file, lerobot-eval output directory, lerobot-eval arguments...
  local name="$1" result="$2" out="$3"; shift 3
  if [ -f "$result" ]; then
    echo "   $name: evaluated ($result)"
    return
  fi
  echo "== $name: lerobot-eval"
  run "$BIN/lerobot-eval" "$@" --output_dir="$out"
  run mkdir -p "$(dirname "$result")"
  run cp "$out/eval_info.json" "$result"
}

record_once() {  # dataset root, recorder command... (recorded into <root>.partial, moved to <root> when complete)
  local root="$1"; shift
  if [ -d "$root" ]; then
    echo "   reusing $root"
    return
  fi
  run rm -rf "$root.partial"  # a recording this recipe started and did not finish
  run "$@" --dataset.root="$root.partial"
  run mv "$root.partial" "$root"
}

# ---- the adapters ----------------------------------------------------------------------------------------------
# Methods: pretrained (the frozen base itself), mt_lora_matched (MT-LoRA at the rank whose trainable parameters
# match hyper_lora_tf's, MATCHED_RANK), mt_lora_r48 (the paper's rank), hyper_lora_mlp, hyper_lora_tf,
# hyper_lora_tf_dropout (the paper's three Hyper-LoRA variants, Appendix 5.3).
MATCHED_RANK=MATCHED_RANK  # set per base by `adapt_and_evaluate` (a placeholder in a dry run before the base exists)
adapter_args() {  # method -> its lerobot-train policy arguments
  local hyper_lora="--policy.type=hyper_lora --policy.text_encoder=$TEXT_ENCODER"
  case "$1" in
    mt_lora_matched) echo "--policy.type=mt_lora --policy.lora_rank=$MATCHED_RANK --policy.lora_alpha=$MATCHED_RANK";;
    mt_lora_r48) echo "--policy.type=mt_lora --policy.lora_rank=48 --policy.lora_alpha=48";;
    hyper_lora_mlp) echo "$hyper_lora --policy.context_encoder=mlp --policy.context_dropout=0";;
    hyper_lora_tf) echo "$hyper_lora --policy.context_encoder=transformer --policy.context_dropout=0";;
    hyper_lora_tf_dropout) echo "$hyper_lora --policy.context_encoder=transformer --policy.context_dropout=0.1";;
    *) echo "METHODS: unknown method '$1' (expected pretrained, mt_lora_matched, mt_lora_r48, hyper_lora_mlp," \
         "hyper_lora_tf or hyper_lora_tf_dropout)" >&2; return 2;;
  esac
}
check_methods() { local m; for m in $METHODS; do [ "$m" = pretrained ] || adapter_args "$m" >/dev/null; done; }

ADAPTERS_PY=("$BIN/python" "$ROOT/recipes/hyper_lora_adapters.py")

# Every method and seed on one base: train (resumably), count the trainable parameters, evaluate each split, and
# for CURVE_SEED evaluate every CURVE_EVERY-th checkpoint on the training tasks. The recipe sets METHODS, SEEDS,
# CURVE_SEED, CURVE_EVERY (0: no curve), ADAPT_STEPS, ADAPT_LR, ADAPT_WARMUP, TRAIN_ACTION_HEAD, TEXT_ENCODER,
# SPLITS (array), ADAPT_TRAIN_ARGS (array: the target dataset and the lerobot-train arguments every run shares) and
#   evaluate <name> <checkpoint> <seed> <results dir> <eval dir> <split>
adapt_and_evaluate() {  # base name, base checkpoint, action-head query (--type=<type> | --base=<checkpoint>),
                        # train dir, eval dir, results dir
  local base="$1" base_ckpt="$2" head_query="$3" train_dir="$4" eval_dir="$5" results="$6"
  local seed method run_dir ckpt method_results save_freq split step
  # One optimiser and schedule for every adapter: the adapters' preset (Octo's AdamW, weight decay 0.01, clip 1),
  # its cosine decaying over this recipe's steps.
  local adapted=(--policy.base_policy_path="$base_ckpt" --policy.optimizer_lr="$ADAPT_LR"
    --policy.scheduler_warmup_steps="$ADAPT_WARMUP" --policy.scheduler_decay_steps="$ADAPT_STEPS")
  if [ "$TRAIN_ACTION_HEAD" = 1 ]; then
    adapted+=(--policy.trainable_base_modules="$("${ADAPTERS_PY[@]}" action-head "$head_query")")
  fi
  if [[ " $METHODS " == *" mt_lora_matched "* ]] && { [ "${DRY_RUN:-0}" != 1 ] || [ -f "$base_ckpt/config.json" ]; }
  then
    MATCHED_RANK="$("${ADAPTERS_PY[@]}" matched-rank --base="$base_ckpt" --matched_to=hyper_lora_tf \
      --hyper_lora="$(adapter_args hyper_lora_tf) ${adapted[*]}" --mt_lora="--policy.type=mt_lora ${adapted[*]}" \
      --out="$results/parameter_match.json")"
  fi
  for seed in $SEEDS; do
    for method in $METHODS; do
      run_dir="$train_dir/$method/seed$seed" method_results="$results/$method/seed$seed"
      if [ "$method" = pretrained ]; then
        ckpt="$base_ckpt"
        [ -f "$method_results/trainable_parameters.json" ] || run "${ADAPTERS_PY[@]}" count "$ckpt" --method="$method" \
          --steps=0 --frozen --out="$method_results/trainable_parameters.json"
      else
        save_freq="$(( (ADAPT_STEPS + 2) / 3 ))"
        [ "$seed" = "$CURVE_SEED" ] && [ "$CURVE_EVERY" -gt 0 ] && save_freq="$CURVE_EVERY"
        # shellcheck disable=SC2046  # adapter_args prints several arguments
        train_run "$base $method seed $seed" "$run_dir" "$ADAPT_STEPS" $(adapter_args "$method") "${adapted[@]}" \
          "${ADAPT_TRAIN_ARGS[@]}" --save_freq="$save_freq" --seed="$seed"
        ckpt="$run_dir/checkpoints/last/pretrained_model"
        [ -f "$method_results/trainable_parameters.json" ] || run "${ADAPTERS_PY[@]}" count "$ckpt" --method="$method" \
          --steps="$ADAPT_STEPS" --out="$method_results/trainable_parameters.json"
      fi
      for split in "${SPLITS[@]}"; do
        evaluate "$base $method seed $seed" "$ckpt" "$seed" "$method_results/$split" \
          "$eval_dir/$method/seed$seed/$split" "$split"
      done
      if [ "$seed" = "$CURVE_SEED" ] && [ "$method" != pretrained ] && [ "$CURVE_EVERY" -gt 0 ]; then
        for (( step = CURVE_EVERY; step < ADAPT_STEPS; step += CURVE_EVERY )); do
          evaluate "$base $method seed $seed step $step" "$(checkpoint_dir "$run_dir" "$ADAPT_STEPS" "$step")" \
            "$seed" "$method_results/learning_curve/step$step" "$eval_dir/$method/seed$seed/learning_curve/step$step" \
            "${SPLITS[0]}"
        done
      fi
    done
  done
}
