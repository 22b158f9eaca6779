#!/usr/bin/env bash
# Gen-HypRL on Meta-World (paper Tables 1-3; Make-An-Agent's split): BC zoo on expert demos of the seen tasks,
# behaviour embeddings from the demos, HypLatent + HypFormer; success on the seen tasks (stored behaviour
# embeddings) and zero-shot on the unseen tasks (behaviour embedding of prompt demos), with and without HypFormer,
# averaged over all sampled policies and over the top-5 / top-10 (picked by the same rollouts, as in the paper).
#
# Decoded policies see what `--env.type=metaworld` gives: the camera image (downsampled to IMAGE x IMAGE and
# flattened, no learned encoder) and the 4-d state; the 39-d raw state (--full_state) only feeds the embeddings.
#
# Defaults are a 2-core CPU size (software rendering: ~0.1-0.3 s per Meta-World step); paper values in brackets:
#   DEMOS=10 expert demos per seen task, PROMPTS=2 per unseen task
#   ZOO_STEPS=4000 ZOO_SAVE_FROM=2000 ZOO_SAVE_EVERY=500 ZOO_SEEDS=2 ZOO_EVAL=1   [SAC zoo: 800 checkpoints/task]
#   HIDDEN=128 (zoo MLP width, as Make-An-Agent's SAC actor) IMAGE=8
#   STEPS=3000 per training stage, BATCH=64 [5000 / 3000 epochs, batch 128], LATENT=1024 [1024]
#   POLICIES=10 sampled policies per task, one episode each [100]
#   EVAL_ENV=metaworld (LeRobot's own env) or mw_multitask (same simulator and success, rendered at the demos'
#   64 px, evaluations with worker processes: several times faster), for the zoo's measurements and lerobot-eval
# Smoke test of the whole pipeline (one seen, one unseen task, tiny sizes): SMOKE=1 recipes/gen_hyprl_metaworld.sh
# Evaluate an earlier run again (e.g. with more sampled policies), skipping steps 1-3: EVAL_ONLY=1 OUT=<that run>
#   POLICIES=20 EVAL_DIR=<OUT>/eval_20 (the same SEEN / UNSEEN / EVAL_ENV as the run)
set -euo pipefail
export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}" MUJOCO_GL="${MUJOCO_GL:-egl}"

if [[ "${SMOKE:-0}" == 1 ]]; then
  : "${OUT:=outputs/gen_hyprl_metaworld_smoke}" "${SEEN:=reach-v3}" "${UNSEEN:=reach-wall-v3}" "${DEMOS:=2}"
  : "${PROMPTS:=1}" "${ZOO_STEPS:=100}" "${ZOO_SAVE_FROM:=50}" "${ZOO_SAVE_EVERY:=50}" "${ZOO_EVAL:=0}"
  : "${HIDDEN:=32}" "${STEPS:=10}" "${BATCH:=16}" "${LATENT:=64}" "${POLICIES:=2}" "${PCA_TASKS:=reach-v3}"
fi
OUT="${OUT:-outputs/gen_hyprl_metaworld}"
SEEN="${SEEN:-window-open-v3 door-open-v3 drawer-open-v3 dial-turn-v3 plate-slide-v3 button-press-v3 handle-press-v3 faucet-close-v3}"
UNSEEN="${UNSEEN:-drawer-close-v3 handle-press-side-v3 door-lock-v3 window-close-v3 reach-wall-v3 coffee-button-v3 button-press-wall-v3 faucet-open-v3}"
DEMOS="${DEMOS:-10}" PROMPTS="${PROMPTS:-2}"
ZOO_STEPS="${ZOO_STEPS:-4000}" ZOO_SAVE_FROM="${ZOO_SAVE_FROM:-2000}" ZOO_SAVE_EVERY="${ZOO_SAVE_EVERY:-500}"
ZOO_SEEDS="${ZOO_SEEDS:-2}" ZOO_EVAL="${ZOO_EVAL:-1}" HIDDEN="${HIDDEN:-128}" IMAGE="${IMAGE:-8}"
STEPS="${STEPS:-3000}" BATCH="${BATCH:-64}" LATENT="${LATENT:-1024}" POLICIES="${POLICIES:-10}"
PCA_TASKS="${PCA_TASKS:-button-press-v3 dial-turn-v3 door-open-v3}"  # the paper's Fig. 4 tasks
EVAL_ENV="${EVAL_ENV:-metaworld}"
case "$EVAL_ENV" in
  metaworld) ENV_ARGS=(--env.type=metaworld) EVAL_ARGS=() ;;
  mw_multitask) ENV_ARGS=(--env.type=mw_multitask --env.observation_size=64) EVAL_ARGS=(--eval.use_async_envs=true) ;;
  *) echo "EVAL_ENV=$EVAL_ENV: expected metaworld or mw_multitask" >&2; exit 2 ;;
esac
comma() { echo "$*" | tr ' ' ','; }
EVAL_DIR="${EVAL_DIR:-$OUT/eval}"
CHECKPOINT="$OUT/train/hypformer/checkpoints/last/pretrained_model"

if [[ "${EVAL_ONLY:-0}" != 1 ]]; then
  # 1. Demos of the seen tasks (training data) and prompt demos of the unseen tasks (their behaviour embeddings).
  lerobot-hyper-record --env.task="$(comma $SEEN)" --episodes_per_task="$DEMOS" --image_size=64 --full_state=true \
    --repo_id=local/mw_seen --root="$OUT/demos"
  lerobot-hyper-record --env.task="$(comma $UNSEEN)" --episodes_per_task="$PROMPTS" --image_size=64 --full_state=true \
    --repo_id=local/mw_prompts --root="$OUT/prompts" --seed=1

  # 2. The zoo: behaviour cloning per seen task, checkpoints along training, each measured in Meta-World.
  lerobot-hyper-zoo --source=bc --dataset.repo_id=local/mw_seen --dataset.root="$OUT/demos" "${ENV_ARGS[@]}" \
    --output_dir="$OUT/zoo" --hidden_dim="$HIDDEN" --image_size="$IMAGE" --steps="$ZOO_STEPS" \
    --save_from_step="$ZOO_SAVE_FROM" --save_every="$ZOO_SAVE_EVERY" --seeds_per_task="$ZOO_SEEDS" \
    --eval_episodes="$ZOO_EVAL"

  # 3. Training, one lerobot-train run per stage, each from the previous stage's checkpoint.
  DATA=(--dataset.repo_id=local/mw_seen --dataset.root="$OUT/demos" --batch_size="$BATCH" --steps="$STEPS"
        --save_freq="$STEPS" --log_freq=100 --num_workers=1)
  lerobot-train --policy.type=gen_hyprl --policy.stage=autoencoder --policy.zoo_path="$OUT/zoo" \
    --policy.autoencoder_latent_dim="$LATENT" --policy.device=cpu --policy.push_to_hub=false "${DATA[@]}" \
    --output_dir="$OUT/train/autoencoder"
  previous="$OUT/train/autoencoder"
  for stage in embedding hyplatent hypformer; do
    lerobot-train --policy.path="$previous/checkpoints/last/pretrained_model" --policy.stage="$stage" "${DATA[@]}" \
      --output_dir="$OUT/train/$stage"
    previous="$OUT/train/$stage"
  done
fi

# 4. Evaluation: episode e of a task runs sampled policy e mod POLICIES (one lerobot-eval per task bounds memory).
PROMPT_ARGS=(--policy.prompt_dataset_repo_id=local/mw_prompts --policy.prompt_dataset_root="$OUT/prompts")
for split in seen unseen; do
  tasks=$([[ $split == seen ]] && echo "$SEEN" || echo "$UNSEEN")
  for task in $tasks; do
    for method in hypformer generator; do
      lerobot-eval --policy.path="$CHECKPOINT" --policy.num_sampled_policies="$POLICIES" "${PROMPT_ARGS[@]}" \
        --policy.use_hypformer="$([[ $method == hypformer ]] && echo true || echo false)" \
        "${ENV_ARGS[@]}" "${EVAL_ARGS[@]}" --env.task="$task" --eval.n_episodes="$POLICIES" \
        --eval.batch_size="$POLICIES" \
        --output_dir="$EVAL_DIR/$split/$method/$task"
    done
  done
done

# 5. The tables (success %) and the PCA of generated against ground-truth latents (paper Fig. 4).
for split in seen unseen; do
  echo "## Meta-World $split tasks"
  python "$(dirname "$0")/gen_hyprl_results.py" --metric=success --policies="$POLICIES" --zoo="$OUT/zoo" \
    --runs "HypFormer=$EVAL_DIR/$split/hypformer" "w/o HypFormer=$EVAL_DIR/$split/generator"
done
python "$(dirname "$0")/gen_hyprl_latent_pca.py" --policy_path="$CHECKPOINT" --zoo_path="$OUT/zoo" \
  --tasks $PCA_TASKS --output="$EVAL_DIR/latent_pca.png"
