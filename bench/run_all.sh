#!/usr/bin/env bash
# Runs every benchmark (each writes bench/results/<name>.json), regenerates the docs tables from them and
# prints the total run time. Sizes are each script's defaults except where a flag is given below (kept so that the
# whole suite stays within about 20 minutes on a 2-core CPU; the tables show the exact command of each).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
START=$SECONDS
run() {
  local began=$SECONDS
  echo "== $*"
  .venv/bin/python "$@"
  echo "-- $1: $((SECONDS - began)) s"
}
run bench/bench_control_loop.py
run bench/bench_training.py
run bench/bench_paraphrase_training.py
run bench/bench_weight_generation.py
run bench/bench_hyper_lora.py
run bench/profile_policies.py
run bench/bench_recording.py
run bench/profile_recording.py
run bench/bench_shadow_map.py
# LeRobot's own env runs about 2 episodes a minute here: one round with lerobot-eval's video recording.
run bench/bench_metaworld_env.py --videos 10 --rounds 1
.venv/bin/python bench/make_readme_table.py
echo "make bench: total $((SECONDS - START)) s"
