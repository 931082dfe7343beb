#!/usr/bin/env bash
# One set-up for the README, the Dockerfile and CI: Debian packages, a .venv at the repository
# root, torch pinned to the 2.13.0 CPU wheel, the service and the robot client installed.
set -euo pipefail
cd "$(dirname "$0")/.."

debs=(libusb-1.0-0 libegl1 libgl1 libgles2 libosmesa6)
missing=()
for p in "${debs[@]}"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
fi

PY=${PYTHON:-python3.11}
command -v "$PY" >/dev/null || PY=python3
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/pip install -q --upgrade pip
# torch first and pinned: an unpinned torch pulls a multi-GB CUDA build.
# TORCH_INDEX_URL picks another wheel index (the Dockerfile's CUDA variant).
.venv/bin/pip install -q "torch==${TORCH_VERSION:-2.13.0}" ${TORCH_INDEX_URL:+--index-url "$TORCH_INDEX_URL"}
.venv/bin/pip install -q -e ./client -e ".[serve,sim,train,cluster,test]"
echo "set-up done: $(.venv/bin/python -c 'import scenegrasp, torch, mujoco; print("scenegrasp", scenegrasp.__version__, "torch", torch.__version__, "mujoco", mujoco.__version__)')"
