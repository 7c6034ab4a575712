#!/usr/bin/env bash
# Exactly what CI runs (.ci/run calls `make test`, which calls this).
set -euo pipefail
VENV=${1:-.venv}
BIN="$VENV/bin"
cd "$(dirname "$0")/.."
export PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-egl}
export DRJIT_CACHE_DIR=${DRJIT_CACHE_DIR:-$PWD/.cache/drjit}
step() { echo; echo "== $*"; }
step "ruff (lint)";        "$BIN/ruff" check .
step "ruff (format)";      "$BIN/ruff" format --check .
step "mypy";               "$BIN/mypy"
step "layering";           "$BIN/lint-imports"
step "pytest";             "$BIN/pytest" -p no:cacheprovider tests hil_tests
