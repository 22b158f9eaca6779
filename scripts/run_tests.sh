#!/usr/bin/env bash
# The test suites as CI runs them: ruff first, then offline, offscreen rendering, every test (the end-to-end CLI
# tests included).
#
#   bash scripts/run_tests.sh              both suites, one after the other, each in parallel workers (TEST_WORKERS,
#                                          default one per core, at most 4): LeRobot 0.4.4 (.venv, the package
#                                          installed editable) and LeRobot 0.7.1 (.venv07, installed from its wheel)
#   bash scripts/run_tests.sh <pytest args>              those tests in .venv (LeRobot 0.4.4)
#   LEROBOT=0.7 bash scripts/run_tests.sh <pytest args>  those tests in .venv07 (LeRobot 0.7.1)
#
# The 0.7 suite is tests/release (install, discovery, the CLI workflow of every policy type), the envs as LeRobot
# 0.7 builds them (tests/envs/test_envhub.py) and the Cheetah-Vel tests that do not depend on the LeRobot release;
# the 0.4.4 suite is every test but tests/release/test_workflow.py, whose workflow the per-policy tests cover there.
set -uo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$ROOT"
export HF_HUB_OFFLINE=1 MUJOCO_GL="${MUJOCO_GL:-egl}" HF_HOME="${HF_HOME:-$ROOT/.cache/huggingface}"
PYTEST_ARGS=(-q -p no:cacheprovider --timeout=1200 --durations=15 -rs)  # -rs: every skip is listed with its reason
SUITE07=(tests/release tests/envs/test_envhub.py tests/envs/cheetah_vel/test_cheetah_vel.py -m "not slow")

run_044() { .venv/bin/python -m pytest "${PYTEST_ARGS[@]}" "$@"; }
# pytest's console script, not `python -m pytest`: the repository root must not be on sys.path, so the tests import
# the installed wheel.
run_07() { .venv07/bin/pytest "${PYTEST_ARGS[@]}" "$@"; }

# ruff (its settings in pyproject.toml) before any test: a lint or format finding fails the run before pytest starts.
LINTED=(lerobot_hyper policies envs recipes bench tests)
lint() {
  "$1/bin/ruff" check "${LINTED[@]}" || {
    echo "ruff check failed (above); \`$1/bin/ruff check --fix ${LINTED[*]}\` fixes the mechanical ones" >&2
    exit 1
  }
  "$1/bin/ruff" format --check "${LINTED[@]}" || {
    echo "ruff format --check failed (above); \`$1/bin/ruff format ${LINTED[*]}\` formats them" >&2
    exit 1
  }
}

if [ $# -gt 0 ]; then
  if [ "${LEROBOT:-0.4}" = 0.7 ]; then lint .venv07; run_07 "$@"; else lint .venv; run_044 "$@"; fi
  exit $?
fi
lint .venv
# Each suite runs in pytest-xdist workers, one per core (at most 4), one torch thread each: most of a test's time is
# single-threaded (subprocess start-up, LeRobot's imports, simulator steps), so workers shorten the wall time, where
# more torch threads per test would only wait on each other. Less than by their number: each test also slows down
# beside the others (subprocesses and simulators share the cores).
# The cores this process may run on (not `nproc`, which reports OMP_NUM_THREADS instead where it is set).
CORES="$(.venv/bin/python -c 'import os; print(len(os.sched_getaffinity(0)))')"
WORKERS="${TEST_WORKERS:-$(( CORES < 4 ? CORES : 4 ))}"
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1
echo "== LeRobot 0.4.4 suite (.venv), $WORKERS workers"
run_044 -n "$WORKERS" tests --ignore=tests/release/test_workflow.py; status_044=$?
echo "== LeRobot 0.7.1 suite (.venv07), $WORKERS workers"
run_07 -n "$WORKERS" "${SUITE07[@]}"; status_07=$?
echo "== LeRobot 0.4.4 suite: exit $status_044; LeRobot 0.7.1 suite: exit $status_07"
[ "$status_044" = 0 ] && [ "$status_07" = 0 ]
