# Sourced by setup.sh and setup_serve.sh: the Debian packages and a virtual environment with torch.

# the Debian libraries open3d's library links against (a slim image has none of them; libidn2:
# open3d's full build, which Python 3.12 and later take)
OPEN3D_DEBS="libusb-1.0-0 libgomp1 libgl1 libegl1 libx11-6 libidn2-0"

# install_debs PKG...: the Debian packages not yet installed (sudo when not root)
install_debs() {
  local missing=()
  for p in "$@"; do dpkg -s "$p" >/dev/null 2>&1 || missing+=("$p"); done
  if [ ${#missing[@]} -gt 0 ]; then
    local SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO="sudo"
    $SUDO apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}"
  fi
}

# venv_with_torch VENV: the virtual environment VENV with pip upgraded and torch installed first and
# pinned (an unpinned torch pulls a multi-GB CUDA build); TORCH_VERSION and TORCH_INDEX_URL (the
# Dockerfile's CUDA variant) pick another build
venv_with_torch() {
  local PY=${PYTHON:-python3.11}
  command -v "$PY" >/dev/null || PY=python3
  "$PY" -c "import ensurepip" 2>/dev/null || install_debs "$(basename "$PY")-venv"  # Debian's Python has venv apart
  [ -x "$1/bin/python" ] || "$PY" -m venv "$1"
  "$1/bin/pip" install -q --upgrade pip
  "$1/bin/pip" install -q "torch==${TORCH_VERSION:-2.13.0}" ${TORCH_INDEX_URL:+--index-url "$TORCH_INDEX_URL"}
}
