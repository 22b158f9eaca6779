#!/usr/bin/env bash
# Runs every benchmark (each writes bench/results/<name>.json) and regenerates the README tables from them.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}"
for script in bench/bench_*.py; do
  echo "== $script"
  .venv/bin/python "$script"
done
.venv/bin/python bench/make_readme_table.py
