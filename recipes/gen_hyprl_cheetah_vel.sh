#!/usr/bin/env bash
# Gen-HypRL on Cheetah-Vel (paper Table 4): one SAC zoo on the 35 training velocities with every checkpoint's own
# rollout, then for each training split (35 velocities and the 10 / 20 / 25 ablation, nested), method and seed the
# generator conditioned on the target velocity, zero-shot on the 5 test velocities (Prompt-DT tasks 2, 7, 15, 23,
# 26), with and without HypFormer, average return over 200-step episodes through lerobot-eval, and on the training
# velocities nearest to them (seen). Beside it: the zoo's policies of the nearest training velocity, those policies
# encoded and decoded by each run's autoencoder (what its latent space keeps of the zoo), and the warm-start teacher
# at the test velocity (the upper reference: every zoo policy is that teacher specialised to one velocity;
# recipes/gen_hyprl_cheetah_vel_baselines.py).
#
# One run per split, method and seed, each resumable: a rerun skips every finished step and redoes an interrupted
# one. Results are collected in RESULTS, where recipes/gen_hyprl_tables.py renders every table from them.
#
# Variables (defaults: the CPU-sized full run; the paper's values in brackets):
#   SAC_WARM_START=80000  one SAC over all training velocities that every velocity's SAC run starts from
#                         (envs/lerobot_hyper_envs/zoo/warm_start.py says why)  [0: from scratch]
#   SAC_STEPS=2000 SAVE_FROM=250 SAVE_EVERY=250  per velocity  [550000 / 150000 / 500: 800 checkpoints]
#   SPLITS="train train_25 train_20 train_10"  [35 and 10]   METHODS="paper before"   SEEDS="0 1"
#     paper: the defaults (own-rollout pairing, Eqs. 3-5); before: a random policy of the velocity as the pair and
#     the authors' 1e3 * MSE term; also authors_mse (paper + that term)
#   POLICIES=20  sampled policies per test velocity, one episode each [100]; BASELINE_EPISODES=20 of the teacher
#   STEPS=2000 (per training stage), BATCH=64 [authors: 5000 / 3000 epochs, batch 128], LATENT=256 [1024]
#   OUT=outputs/gen_hyprl_cheetah_vel  RESULTS=$OUT/results
# Smoke test of the whole protocol in a few minutes: SMOKE=1 bash recipes/gen_hyprl_cheetah_vel.sh
set -euo pipefail
export HF_HUB_OFFLINE="${HF_HUB_OFFLINE:-1}" MUJOCO_GL="${MUJOCO_GL:-egl}"
HERE="$(cd "$(dirname "${BASH_SOURCE[0]}")" && pwd)"
source "$HERE/gen_hyprl_steps.sh"

if [[ "${SMOKE:-0}" == 1 ]]; then
  : "${OUT:=outputs/gen_hyprl_cheetah_vel_smoke}" "${ZOO_TASKS:=1,3,8}" "${SPLITS:=1,3,8 1,8}" "${SAC_STEPS:=300}"
  : "${SAVE_FROM:=200}" "${SAVE_EVERY:=50}" "${POLICIES:=4}" "${STEPS:=10}" "${BATCH:=16}" "${LATENT:=32}"
  : "${TEST_TASKS:=2 7}" "${SAC_LEARNING_STARTS:=100}" "${SAC_WARM_START:=300}" "${BASELINE_EPISODES:=2}"
  : "${EPISODE_LENGTH:=50}" "${EVAL_BATCH:=2}"
fi
OUT="${OUT:-outputs/gen_hyprl_cheetah_vel}"
RESULTS="${RESULTS:-$OUT/results}"
ZOO_TASKS="${ZOO_TASKS:-train}"
SPLITS="${SPLITS:-train train_25 train_20 train_10}" METHODS="${METHODS:-paper before}" SEEDS="${SEEDS:-0 1}"
SAC_WARM_START="${SAC_WARM_START:-80000}" SAC_LEARNING_STARTS="${SAC_LEARNING_STARTS:-5000}"
SAC_STEPS="${SAC_STEPS:-2000}" SAVE_FROM="${SAVE_FROM:-250}" SAVE_EVERY="${SAVE_EVERY:-250}"
POLICIES="${POLICIES:-20}" EVAL_BATCH="${EVAL_BATCH:-10}" BASELINE_EPISODES="${BASELINE_EPISODES:-20}"
STEPS="${STEPS:-2000}" BATCH="${BATCH:-64}" LATENT="${LATENT:-256}" NUM_WORKERS="${NUM_WORKERS:-1}"
TEST_TASKS="${TEST_TASKS:-2 7 15 23 26}" EPISODE_LENGTH="${EPISODE_LENGTH:-200}"
ENV=(--env.type=cheetah_vel --env.episode_length="$EPISODE_LENGTH")

# 1. The zoo: SAC per training velocity from the shared warm start, every checkpoint measured and its own rollout
#    recorded; resumes an interrupted build (the warm start too, once it is saved).
ZOO="$OUT/zoo"
if ! zoo_is_complete "$ZOO"; then
  resume=$([[ -f "$ZOO/build.json" ]] && echo true || echo false)
  lerobot-hyper-zoo --source=sac "${ENV[@]}" --env.task="$ZOO_TASKS" --output_dir="$ZOO" --resume="$resume" \
    --sac_warm_start_steps="$SAC_WARM_START" --steps="$SAC_STEPS" --save_from_step="$SAVE_FROM" \
    --save_every="$SAVE_EVERY" --sac_learning_starts="$SAC_LEARNING_STARTS" --eval_episodes=1 --rollout_episodes=1
fi
ROLLOUTS_REPO_ID="$(rollouts_repo_id "$ZOO")"

# 2. The references at the test velocities: the teacher once, the nearest zoo policies per split.
[[ -f "$OUT/baselines/teacher.json" ]] || python "$HERE/gen_hyprl_cheetah_vel_baselines.py" teacher --zoo="$ZOO" \
  --test $TEST_TASKS --episodes="$BASELINE_EPISODES" --output="$OUT/baselines/teacher.json"

method_flags() {
  case "$1" in
    paper) echo "" ;;
    authors_mse) echo "--policy.generator_reconstruction_weight=1000" ;;
    before) echo "--policy.pairing=task --policy.generator_reconstruction_weight=1000" ;;
    *) echo "METHODS: unknown method '$1' (expected paper, before, authors_mse)" >&2; exit 2 ;;
  esac
}

nearest_tasks() {  # split -> its training velocities nearest to the test ones, comma-separated (nearest_zoo.json)
  python -c 'import json, sys; tasks = json.load(open(sys.argv[1]))["tasks"].values()
print(",".join(sorted({str(t["nearest_task"]) for t in tasks}, key=int)))' "$OUT/baselines/$1/nearest_zoo.json"
}

for split in $SPLITS; do
  [[ -f "$OUT/baselines/$split/nearest_zoo.json" ]] || python "$HERE/gen_hyprl_cheetah_vel_baselines.py" \
    nearest_zoo --zoo="$ZOO" --train="$split" --test $TEST_TASKS --output="$OUT/baselines/$split/nearest_zoo.json"
  # The split's velocities only: their rollout episodes, hence their policies.
  episodes="$(python "$HERE/zoo_split_episodes.py" "$ZOO/rollouts" "$split")"
  data=(--dataset.repo_id="$ROLLOUTS_REPO_ID" --dataset.root="$ZOO/rollouts" --dataset.episodes="$episodes")
  for method in $METHODS; do
    read -r -a flags <<< "$(method_flags "$method")"
    for seed in $SEEDS; do
      run="$OUT/runs/$split/$method/seed$seed"
      # 3. Training, one lerobot-train run per stage (the condition is the velocity: no embedding stage).
      train_stage "$run" autoencoder --policy.type=gen_hyprl --policy.stage=autoencoder --policy.zoo_path="$ZOO" \
        --policy.condition=task_parameter --policy.noise_dim=4 --policy.autoencoder_latent_dim="$LATENT" \
        --policy.device=cpu --policy.push_to_hub=false "${flags[@]}" "${data[@]}" --seed="$seed"
      previous="$run/train/autoencoder"
      for stage in hyplatent hypformer; do
        train_stage "$run" "$stage" --policy.path="$previous/checkpoints/last/pretrained_model" \
          --policy.stage="$stage" "${data[@]}" --seed="$seed"
        previous="$run/train/$stage"
      done
      # What the autoencoder keeps of the zoo: the nearest-zoo policies encoded and decoded by this run.
      round_trip="$OUT/baselines/$split/$method/seed$seed/autoencoder.json"
      [[ -f "$round_trip" ]] || python "$HERE/gen_hyprl_cheetah_vel_baselines.py" autoencoder --zoo="$ZOO" \
        --train="$split" --test $TEST_TASKS --policy_path="$previous/checkpoints/last/pretrained_model" \
        --output="$round_trip"
      # 4. Zero-shot on the test velocities, one lerobot-eval per variant (reports each velocity), and on the
      #    training velocities nearest to them (seen: does the generator reproduce what it was trained on?).
      for eval_split in test seen; do
        tasks="$([[ $eval_split == test ]] && echo $TEST_TASKS | tr ' ' , || nearest_tasks "$split")"
        for variant in hypformer generator; do
          dir="$run/eval/$eval_split/$variant"
          [[ -f "$dir/eval_info.json" ]] && continue
          lerobot-eval --policy.path="$previous/checkpoints/last/pretrained_model" \
            --policy.use_hypformer="$([[ $variant == hypformer ]] && echo true || echo false)" \
            --policy.num_sampled_policies="$POLICIES" "${ENV[@]}" --env.render_size=64 --env.task="$tasks" \
            --eval.n_episodes="$POLICIES" --eval.batch_size="$EVAL_BATCH" --seed=1000 --output_dir="$dir"
        done
      done
    done
  done
done

# 5. Results: the raw files, then every table.
python "$HERE/gen_hyprl_tables.py" collect --domain=cheetah_vel --out="$OUT" --results="$RESULTS" \
  --settings POLICIES="$POLICIES" SPLITS="$SPLITS" SAC_WARM_START="$SAC_WARM_START" SAC_STEPS="$SAC_STEPS" \
  SAVE_FROM="$SAVE_FROM" SAVE_EVERY="$SAVE_EVERY" STEPS="$STEPS" BATCH="$BATCH" LATENT="$LATENT" \
  TEST_TASKS="$TEST_TASKS" BASELINE_EPISODES="$BASELINE_EPISODES"
python "$HERE/gen_hyprl_tables.py" cheetah_vel "$RESULTS"
