#!/usr/bin/env bash
# Gen-HypRL on Meta-World, the paper's protocol (Tables 1-3, Fig. 4; Make-An-Agent's split): a SAC zoo on the 39-d
# state of the 8 seen tasks with every checkpoint's own rollout, the four training stages on those rollouts, and
# success on the 8 seen and the 8 unseen tasks (zero-shot) through lerobot-eval, each sampled policy generated from
# one prompt demo of its task; mean over the sampled policies and over the best 5 / 10 (picked by the same
# rollouts, as the paper's). Then the PCA of generated latents (Fig. 4) and its quantification.
#
# One run per method and seed, each resumable: a rerun skips every finished step (zoo build, training stage,
# evaluation) and redoes an interrupted one. Results (raw eval_info.json, the zoo's summary, the PCA numbers) are
# collected in RESULTS, where recipes/gen_hyprl_tables.py renders every table from them.
#
# Variables (defaults: the full size; the paper's values in brackets):
#   SEEN / UNSEEN  the paper's Table 1 / Table 3 tasks
#   ZOO_SOURCE=sac  [SAC on the state] or bc (behaviour cloning on the seen demos, state only)
#   ZOO_STEPS=300000 ZOO_SAVE_FROM=150000 ZOO_SAVE_EVERY=1000  SAC steps per task, checkpoints from / every
#     [150k, then 800 checkpoints every 500 steps]
#   DEMOS=10 PROMPTS=10  prompt demos per seen / unseen task (recorded 3 steps past success, as the zoo's rollouts)
#   STEPS=3000 per training stage, BATCH=128 [authors: 5000 / 3000 epochs, batch 128], LATENT=1024 [1024]
#   POLICIES=20  sampled policies per task, one episode each [100]; EVAL_BATCH=5 episodes at a time per task
#     (lerobot-eval builds every task's envs at once: about 45 MB each)
#   VIDEOS=false  lerobot-eval's videos blank (true: drawn, the evaluation's largest cost)
#   METHODS="paper before"  paper: the defaults (own-rollout pairing, tau_e = (h, v), Eqs. 3-5); before: demo
#     episodes paired with a random zoo policy of their task, h only, the authors' 1e3 * MSE term; also
#     authors_mse (paper + that term) and h_only (paper with h alone)
#   SEEDS="0 1"
#   OUT=outputs/gen_hyprl_metaworld  RESULTS=$OUT/results
# Smoke test of the whole protocol (one seen, one unseen task, tiny sizes): SMOKE=1 bash recipes/gen_hyprl_metaworld.sh
set -euo pipefail
export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}" MUJOCO_GL="${MUJOCO_GL:-egl}"
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/gen_hyprl_steps.sh"

if [[ "${SMOKE:-0}" == 1 ]]; then
  : "${OUT:=outputs/gen_hyprl_metaworld_smoke}" "${SEEN:=reach-v3 button-press-topdown-v3}" "${UNSEEN:=reach-wall-v3}"
  : "${DEMOS:=2}" "${PROMPTS:=2}" "${ZOO_STEPS:=300}" "${ZOO_SAVE_FROM:=200}" "${ZOO_SAVE_EVERY:=50}"
  : "${SAC_LEARNING_STARTS:=100}" "${EPISODE_LENGTH:=60}" "${HIDDEN:=32}" "${STEPS:=10}" "${BATCH:=16}"
  : "${LATENT:=64}" "${POLICIES:=4}" "${PCA_TASKS:=reach-v3 button-press-topdown-v3}" "${PCA_SAMPLES:=8}"
  : "${EVAL_BATCH:=2}" "${SMALL_MODEL:=1}"
fi
OUT="${OUT:-outputs/gen_hyprl_metaworld}"
RESULTS="${RESULTS:-$OUT/results}"
SEEN="${SEEN:-window-open-v3 door-open-v3 drawer-open-v3 dial-turn-v3 plate-slide-v3 button-press-v3 handle-press-v3 faucet-close-v3}"
UNSEEN="${UNSEEN:-drawer-close-v3 handle-press-side-v3 door-lock-v3 window-close-v3 reach-wall-v3 coffee-button-v3 button-press-wall-v3 faucet-open-v3}"
ZOO_SOURCE="${ZOO_SOURCE:-sac}"
ZOO_STEPS="${ZOO_STEPS:-300000}" ZOO_SAVE_FROM="${ZOO_SAVE_FROM:-150000}" ZOO_SAVE_EVERY="${ZOO_SAVE_EVERY:-1000}"
SAC_LEARNING_STARTS="${SAC_LEARNING_STARTS:-10000}" HIDDEN="${HIDDEN:-128}"
EPISODE_LENGTH="${EPISODE_LENGTH:-500}"  # Meta-World's step limit
DEMOS="${DEMOS:-10}" PROMPTS="${PROMPTS:-10}"
STEPS="${STEPS:-3000}" BATCH="${BATCH:-128}" LATENT="${LATENT:-1024}" POLICIES="${POLICIES:-20}"
EVAL_BATCH="${EVAL_BATCH:-5}" NUM_WORKERS="${NUM_WORKERS:-1}"
METHODS="${METHODS:-paper before}" SEEDS="${SEEDS:-0 1}"
PCA_TASKS="${PCA_TASKS:-button-press-v3 dial-turn-v3 door-open-v3}"  # the paper's Fig. 4 tasks
PCA_SAMPLES="${PCA_SAMPLES:-50}"
comma() { echo "$*" | tr ' ' ','; }
# The state-only env: nothing is rendered, so lerobot-eval's videos (10 episodes per task, ~30 ms of CPU per frame
# when drawn) are blank unless VIDEOS=true, which draws them at 64 px.
ENV=(--env.type=mw_multitask --env.obs_type=agent_pos --env.full_state=true --env.episode_length="$EPISODE_LENGTH")
VIDEO=(--env.render_videos="${VIDEOS:-false}" --env.observation_size=64 --env.render_size=64)
SIZES=()
if [[ "${SMALL_MODEL:-0}" == 1 ]]; then  # a model small enough for the smoke test's seconds per stage
  SIZES=(--policy.embedding_dim=16 --policy.embedding_hidden_dim=64 --policy.noise_dim=8
         --policy.generator_hidden_dims=[64,32] --policy.discriminator_hidden_dims=[64,32]
         --policy.auxiliary_hidden_dims=[32] --policy.hypformer_dim=32 --policy.hypformer_num_heads=4
         --policy.hypformer_feedforward_dim=64)
fi

# 1. Prompt demos of the seen and the unseen tasks (state only, 3 steps past success, as the zoo's rollouts).
record() {  # record <root> <repo id> <tasks> <episodes> <seed>
  [[ -f "$1/meta/info.json" ]] && return
  lerobot-hyper-record --env.task="$(comma $3)" --episodes_per_task="$4" --obs_type=agent_pos --full_state=true \
    --post_success_steps=3 --dataset.repo_id="$2" --dataset.root="$1" --seed="$5"
}
record "$OUT/demos" local/mw_seen_demos "$SEEN" "$DEMOS" 0
record "$OUT/prompts" local/mw_unseen_prompts "$UNSEEN" "$PROMPTS" 1

# 2. The zoo: every checkpoint measured and its own rollout recorded; resumes an interrupted build.
ZOO="$OUT/zoo"
if ! zoo_is_complete "$ZOO"; then
  resume=$([[ -f "$ZOO/build.json" ]] && echo true || echo false)
  if [[ "$ZOO_SOURCE" == sac ]]; then
    lerobot-hyper-zoo --source=sac "${ENV[@]}" --env.task="$(comma $SEEN)" --output_dir="$ZOO" --resume="$resume" \
      --hidden_dim="$HIDDEN" --steps="$ZOO_STEPS" --save_from_step="$ZOO_SAVE_FROM" --save_every="$ZOO_SAVE_EVERY" \
      --sac_learning_starts="$SAC_LEARNING_STARTS" --eval_episodes=1 --rollout_episodes=1 --post_success_steps=3
  else
    lerobot-hyper-zoo --source=bc --dataset.repo_id=local/mw_seen_demos --dataset.root="$OUT/demos" "${ENV[@]}" \
      --state_keys='[observation.environment_state]' --image_size=0 --output_dir="$ZOO" --resume="$resume" \
      --hidden_dim="$HIDDEN" --steps="$ZOO_STEPS" --save_from_step="$ZOO_SAVE_FROM" \
      --save_every="$ZOO_SAVE_EVERY" --seeds_per_task=2 --eval_episodes=1 --rollout_episodes=1 --post_success_steps=3
  fi
fi
ROLLOUTS_REPO_ID="$(rollouts_repo_id "$ZOO")"

method_flags() {  # the training data and switches of a method
  case "$1" in
    paper) echo "--dataset.repo_id=$ROLLOUTS_REPO_ID --dataset.root=$ZOO/rollouts" ;;
    authors_mse) echo "--dataset.repo_id=$ROLLOUTS_REPO_ID --dataset.root=$ZOO/rollouts --policy.generator_reconstruction_weight=1000" ;;
    h_only) echo "--dataset.repo_id=$ROLLOUTS_REPO_ID --dataset.root=$ZOO/rollouts --policy.behaviour_condition=trajectory" ;;
    before) echo "--dataset.repo_id=local/mw_seen_demos --dataset.root=$OUT/demos --policy.pairing=task --policy.behaviour_condition=trajectory --policy.generator_reconstruction_weight=1000" ;;
    *) echo "METHODS: unknown method '$1' (expected paper, before, authors_mse, h_only)" >&2; exit 2 ;;
  esac
}

for method in $METHODS; do
  for seed in $SEEDS; do
    run="$OUT/runs/$method/seed$seed"
    read -r -a flags <<< "$(method_flags "$method")"
    # 3. Training, one lerobot-train run per stage, each from the previous stage's checkpoint.
    train_stage "$run" autoencoder --policy.type=gen_hyprl --policy.stage=autoencoder --policy.zoo_path="$ZOO" \
      --policy.autoencoder_latent_dim="$LATENT" --policy.device=cpu --policy.push_to_hub=false "${SIZES[@]}" \
      "${flags[@]}" --seed="$seed"
    previous="$run/train/autoencoder"
    for stage in embedding hyplatent hypformer; do
      train_stage "$run" "$stage" --policy.path="$previous/checkpoints/last/pretrained_model" --policy.stage="$stage" \
        "${flags[@]}" --seed="$seed"
      previous="$run/train/$stage"
    done
    checkpoint="$previous/checkpoints/last/pretrained_model"

    # 4. Evaluation: sampled policy e of a task runs episode e and is generated from its prompt demo e mod DEMOS.
    for split in seen unseen; do
      if [[ $split == seen ]]; then tasks=$SEEN prompts=(local/mw_seen_demos "$OUT/demos")
      else tasks=$UNSEEN prompts=(local/mw_unseen_prompts "$OUT/prompts"); fi
      for variant in hypformer generator; do
        dir="$run/eval/$split/$variant"
        [[ -f "$dir/eval_info.json" ]] && continue
        lerobot-eval --policy.path="$checkpoint" --policy.num_sampled_policies="$POLICIES" \
          --policy.use_hypformer="$([[ $variant == hypformer ]] && echo true || echo false)" \
          --policy.prompt_dataset_repo_id="${prompts[0]}" --policy.prompt_dataset_root="${prompts[1]}" \
          "${ENV[@]}" "${VIDEO[@]}" --env.task="$(comma $tasks)" --eval.n_episodes="$POLICIES" \
          --eval.batch_size="$EVAL_BATCH" --seed=1000 --output_dir="$dir"
      done
    done

    # 5. The PCA of generated against the zoo's latents (Fig. 4), and for every seen task how often a generated
    #    latent's nearest zoo latent is one of its own task's.
    [[ -f "$run/latent_pca.json" ]] || python "$HERE/gen_hyprl_latent_pca.py" --policy_path="$checkpoint" \
      --zoo_path="$ZOO" --prompt_dataset_repo_id=local/mw_seen_demos --prompt_dataset_root="$OUT/demos" \
      --plot_tasks $PCA_TASKS --num_samples="$PCA_SAMPLES" --output="$run/latent_pca"
  done
done

# 6. Results: the raw files, then every table.
python "$HERE/gen_hyprl_tables.py" collect --domain=metaworld --out="$OUT" --results="$RESULTS" \
  --settings POLICIES="$POLICIES" SEEN="$SEEN" UNSEEN="$UNSEEN" ZOO_SOURCE="$ZOO_SOURCE" ZOO_STEPS="$ZOO_STEPS" \
  STEPS="$STEPS" BATCH="$BATCH" LATENT="$LATENT" DEMOS="$DEMOS" PROMPTS="$PROMPTS"
python "$HERE/gen_hyprl_tables.py" metaworld "$RESULTS"
