#!/usr/bin/env bash
# One set-up for the README and CI: Debian packages, a .venv at the repository root, torch pinned
# to the 2.13.0 CPU wheel, the robot client and the service with every extra (development).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/common.sh
install_debs $OPEN3D_DEBS libgles2 libosmesa6 chromium openssl  # open3d's; headless MuJoCo (EGL, GLES, OSMesa);
# Chromium for the viewer page's browser test; openssl for the TLS test
venv_with_torch .venv
.venv/bin/pip install -q -c constraints.txt -e ./client -e ".[serve,sim,train,cluster,test]"  # the tested versions
echo "set-up done: $(.venv/bin/python -c 'import scenegrasp, torch, mujoco; print("scenegrasp", scenegrasp.__version__, "torch", torch.__version__, "mujoco", mujoco.__version__)')"
