#!/usr/bin/env bash
# The test suite as CI runs it: offline, offscreen rendering, every test (the end-to-end CLI tests included).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}" HF_HOME="${HF_HOME:-$ROOT/.cache/huggingface}"
exec .venv/bin/python -m pytest -q -p no:cacheprovider --timeout=1200 --durations=15 -rs "$@"  # -rs: every skip is listed with its reason
