#!/usr/bin/env bash
# Creates .venv07/: the environment of a user of LeRobot's current release, Python 3.12 with
# `pip install "lerobot[dataset,training]==0.7.1"` (LeRobot's own pins), then this package from a wheel built from
# this checkout, installed with its extras by pip exactly as a user installs it. Fails unless `pip check` passes
# and lerobot is still 0.7.1 afterwards. Idempotent: the LeRobot layer is rebuilt only when this script changes,
# the package only when its sources change (seconds).
#
# Env vars: VENV07 (default <repo>/.venv07), PYTHON312 (a Python 3.12 interpreter; default python3.12 on PATH,
# else pyenv's newest 3.12), EXTRAS07 (the extras installed with the wheel).
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${VENV07:-$ROOT/.venv07}"
LEROBOT_VERSION=0.7.1
EXTRAS="${EXTRAS07:-metaworld,cheetah_vel,text,peft,analysis,test,libero}"

find_python312() {
  # pyenv's python3.12 shim is on PATH even where it refuses to run, so each candidate is tried.
  local pyenv_root="${PYENV_ROOT:-$HOME/.pyenv}" candidate
  for candidate in "${PYTHON312:-}" python3.12 $(ls -d "$pyenv_root"/versions/3.12.*/bin/python 2>/dev/null | sort -rV); do
    if [ -n "$candidate" ] && "$candidate" -c 'import sys; assert sys.version_info[:2] == (3, 12)' 2>/dev/null; then
      echo "$candidate"; return
    fi
  done
  echo "[setup07] no Python 3.12 found (LeRobot $LEROBOT_VERSION needs >= 3.12): set PYTHON312=<interpreter>" >&2
  exit 1
}

# --base-only: only the LeRobot layer (what scripts/setup_env.sh runs beside .venv's install; the package layer builds
# a wheel from this checkout, which must not run beside .venv's editable install of the same tree).
BASE_ONLY=0; [ "${1:-}" = --base-only ] && BASE_ONLY=1

PIP=("$VENV/bin/python" -m pip --disable-pip-version-check)
base_stamp="$(sha256sum "$ROOT/scripts/setup_venv07.sh" | cut -c1-16)"
if [ ! -f "$VENV/.base-stamp" ] || [ "$(cat "$VENV/.base-stamp")" != "$base_stamp" ]; then
  rm -rf "$VENV"
  PY="$(find_python312)"
  echo "[setup07] $("$PY" --version) -> $VENV: pip install lerobot[dataset,training]==$LEROBOT_VERSION"
  "$PY" -m venv "$VENV"
  "${PIP[@]}" install -q --upgrade "pip>=24"
  "${PIP[@]}" install -q "lerobot[dataset,training]==$LEROBOT_VERSION"
  echo "$base_stamp" > "$VENV/.base-stamp"
fi
[ "$BASE_ONLY" = 1 ] && exit 0

# Everything that goes into the wheel, so an edited module is rebuilt and reinstalled.
package_stamp="$(cd "$ROOT" && { cat pyproject.toml README.md LICENSE
  find lerobot_hyper policies envs -type f \( -name '*.py' -o -name '*.md' -o -name '*.json' \) | sort | xargs cat
  } | sha256sum | cut -c1-16)-$EXTRAS"
if [ ! -f "$VENV/.package-stamp" ] || [ "$(cat "$VENV/.package-stamp")" != "$package_stamp" ]; then
  dist="$VENV/dist"
  rm -rf "$dist" "$ROOT/build"  # setuptools' build/ would carry modules deleted since the last build
  "${PIP[@]}" wheel -q --no-deps --wheel-dir "$dist" "$ROOT"
  rm -rf "$ROOT/build"
  wheel="$(ls "$dist"/lerobot_policy_hyper-*.whl)"
  # A user upgrading from an older build of the same version: pip keeps an installed version unless it is removed.
  "${PIP[@]}" uninstall -q -y lerobot_policy_hyper 2>/dev/null || true
  echo "[setup07] pip install $(basename "$wheel")[$EXTRAS]"
  "${PIP[@]}" install -q "$wheel[$EXTRAS]"
  "${PIP[@]}" check
  installed="$("$VENV/bin/python" -c "import importlib.metadata as m; print(m.version('lerobot'))")"
  if [ "$installed" != "$LEROBOT_VERSION" ]; then
    echo "[setup07] installing the package changed lerobot $LEROBOT_VERSION to $installed" >&2
    exit 1
  fi
  if [[ ",$EXTRAS," == *,libero,* ]]; then
    # The README's step for the libero extra: LIBERO's config pointing at the asset wheels, inside the venv.
    (cd /tmp && "$VENV/bin/python" -c "from lerobot_hyper_envs.libero.config import write_config; write_config()")
  fi
  echo "$package_stamp" > "$VENV/.package-stamp"
fi
(cd /tmp && "$VENV/bin/python" -c "import lerobot, torch, transformers, huggingface_hub, lerobot_policy_hyper; print('[setup07] lerobot', lerobot.__version__, '| torch', torch.__version__, '| transformers', transformers.__version__, '| huggingface-hub', huggingface_hub.__version__)")
