#!/usr/bin/env bash
# Creates .venv (Python >= 3.12) with the package built in release mode and its test extras.
# Idempotent: re-running only rebuilds the Rust extension.
set -euo pipefail
cd "$(dirname "$0")/.."

find_python() {
  for cand in "${PYTHON:-}" python3.13 python3.12 "$HOME/.pyenv/versions/3.12.1/bin/python3.12"; do
    [ -n "$cand" ] || continue
    if command -v "$cand" >/dev/null 2>&1 && "$cand" -c 'import sys; sys.exit(sys.version_info < (3, 12))' 2>/dev/null; then
      echo "$cand"; return 0
    fi
  done
  # pyenv shims need a version selected.
  if PYENV_VERSION=3.12.1 python3.12 -c 'import sys' 2>/dev/null; then echo "env PYENV_VERSION=3.12.1 python3.12"; return 0; fi
  echo "no Python >= 3.12 found (set PYTHON=...)" >&2; return 1
}

if [ ! -x .venv/bin/python ]; then
  PY=$(find_python)
  $PY -m venv .venv
fi
. .venv/bin/activate
python -m pip install -q --upgrade pip
python -m pip install -q "maturin>=1.7,<2"
# Runtime and test dependencies (declared in pyproject.toml) and the extension, built in release
# mode ([tool.maturin] profile) into the source tree (editable install).
# VIVIDEX_LEROBOT=1 (what .ci/run sets): also the LeRobot extra and the policy plugin
# (docs/lerobot.md; lerobot pins torch < 2.12, ~6 GB with torch's CUDA wheels, minutes).
if [ "${VIVIDEX_LEROBOT:-0}" = "1" ]; then
  python -m pip install -q -e ".[test,lerobot]" --no-build-isolation
  python -m pip install -q ./plugins/lerobot_policy_vividex
else
  python -m pip install -q -e ".[test]" --no-build-isolation
fi
python -c "import vividex_envs, sys; print('vividex_envs', vividex_envs.__version__, vividex_envs.build_profile, sys.version.split()[0])"
