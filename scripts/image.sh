#!/usr/bin/env bash
# Build the serving image (Dockerfile) with podman and print its size. The base is Debian SUITE
# (bookworm, the default: Python 3.11; trixie: Python 3.13), made by mmdebstrap from Debian's
# packages alone and imported as localhost/scenegrasp-base:SUITE (once; no image registry is needed).
#   scripts/image.sh [--host-pip] [--debian SUITE] [TAG]    (TAG default localhost/scenegrasp:latest)
# --host-pip: the build sees this host's pip configuration and every local path it names (a
# wheel folder, a file:// index, a CA bundle, a constraints file), read-only, and takes torch
# from there instead of PyTorch's CPU index: for a build host that reaches only its own package
# mirror. podman runs with deploy/podman/containers.conf unless CONTAINERS_CONF says otherwise.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/common.sh
HOST_PIP=0 SUITE=bookworm
while [ $# -gt 0 ]; do
  case "$1" in
    --host-pip) HOST_PIP=1; shift ;;
    --debian) SUITE=$2; shift 2 ;;
    *) break ;;
  esac
done
TAG=${1:-localhost/scenegrasp:latest}
BASE=localhost/scenegrasp-base:$SUITE
install_debs podman runc mmdebstrap uidmap
export CONTAINERS_CONF=${CONTAINERS_CONF:-$PWD/deploy/podman/containers.conf}
if ! podman image exists "$BASE"; then
  tmp=$(mktemp -d)
  mmdebstrap --quiet --variant=apt --include=python3,python3-venv,ca-certificates,passwd "$SUITE" "$tmp/base.tar"
  podman import --quiet "$tmp/base.tar" "$BASE" >/dev/null
  rm -rf "$tmp"
fi
args=(--network host --build-arg "BASE=$BASE" --tag "$TAG")
if [ "$HOST_PIP" = 1 ]; then
  conf=$(mktemp -d)
  trap 'rm -rf "$conf"' EXIT
  args+=(--build-arg TORCH_INDEX_URL=)
  while read -r volume; do args+=(--volume "$volume"); done < <(python3 scripts/host_pip.py "$conf/pip.conf")
fi
podman build --quiet "${args[@]}" . >/dev/null
# the layers an earlier build of TAG left untagged (housekeeping: a layer that a build container,
# such as an interrupted build's, still holds stays)
podman image prune --force >/dev/null 2>&1 || echo "some untagged layers are still in use; they stay" >&2
size=$(podman image inspect --format '{{.Size}}' "$TAG")
echo "built $TAG: $((size / 1000000)) MB"
