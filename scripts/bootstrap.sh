#!/usr/bin/env bash
# Installs what the cell needs on a fresh Debian 12 machine: system libraries, then the venv.
# Idempotent: anything already present is left alone.
set -euo pipefail
VENV=${1:-.venv}
cd "$(dirname "$0")/.."

# Debian packages: EGL + Mesa llvmpipe for headless pyrender, libLLVM 19 for Mitsuba's LLVM
# backend (bookworm's default libLLVM 15 aborts inside Dr.Jit), socat for tests of the serial twin,
# chromium for the HMI's browser tests (Playwright drives it; its own browser download is not used).
DEBS=(libegl1 libgl1-mesa-dri libgles2 libllvm19 socat chromium)
missing=()
for p in "${DEBS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "bootstrap: installing Debian packages: ${missing[*]}"
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq "${missing[@]}"
fi

PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
if [ ! -x "$VENV/bin/python" ]; then
  echo "bootstrap: creating $VENV with $($PY --version)"
  "$PY" -m venv "$VENV"
fi
"$VENV/bin/python" -m pip install -q --upgrade pip
echo "bootstrap: installing pinned requirements (requirements.lock)"
"$VENV/bin/python" -m pip install -q -r requirements.lock
"$VENV/bin/python" -m pip install -q --no-deps --no-build-isolation -e .
echo "bootstrap: done"
