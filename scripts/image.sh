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
  args+=(--build-arg TORCH_INDEX_URL= --volume "$conf/pip.conf:/etc/pip.conf:ro")
  while read -r path; do args+=(--volume "$path:$path:ro"); done < <(python3 - "$conf/pip.conf" <<'PY'
# pip's merged configuration (its files and PIP_* variables) as one pip.conf, and the local paths it names
import configparser, os, subprocess, sys
merged, paths = configparser.ConfigParser(), set()
for line in subprocess.run([sys.executable, "-m", "pip", "config", "list"], capture_output=True, text=True, check=True).stdout.splitlines():
    key, _, value = line.partition("=")
    section, _, name = key.removeprefix(":env:").rpartition(".")
    section = section or "global"
    value = value.strip("'\"")
    merged.setdefault(section, {})
    merged[section][name] = value
    for token in value.split():  # a file:// index links its files beside it, in the folder above
        path = os.path.dirname(token.removeprefix("file://").rstrip("/")) if token.startswith("file://") else token
        if path.startswith("/") and os.path.exists(path):
            paths.add(path)
with open(sys.argv[1], "w") as f:
    merged.write(f)
print("\n".join(sorted(paths)))
PY
)
fi
podman build --quiet "${args[@]}" . >/dev/null
podman image prune --force >/dev/null  # the layers an earlier build of TAG left untagged
size=$(podman image inspect --format '{{.Size}}' "$TAG")
echo "built $TAG: $((size / 1000000)) MB"
