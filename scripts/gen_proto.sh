#!/usr/bin/env bash
# Regenerate the gRPC stubs of proto/scenegrasp/v2/planner.proto into the client package
# (scenegrasp_client/_proto), which the server imports too. protoc names the modules after the
# proto path (scenegrasp.v2...), which would clash with the server package, so the stub's import
# of its messages is rewritten to a relative one. Needs grpcio-tools (the `test` extra pins the version that made the committed stubs).
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
OUT=${1:-client/scenegrasp_client/_proto}
tmp=$(mktemp -d)
"$PY" -m grpc_tools.protoc -Iproto --python_out="$tmp" --grpc_python_out="$tmp" proto/scenegrasp/v2/planner.proto
mkdir -p "$OUT"
cp "$tmp/scenegrasp/v2/planner_pb2.py" "$OUT/planner_pb2.py"
sed 's/^from scenegrasp.v2 import planner_pb2 as/from . import planner_pb2 as/' "$tmp/scenegrasp/v2/planner_pb2_grpc.py" > "$OUT/planner_pb2_grpc.py"
[ -f "$OUT/__init__.py" ] || echo '"""Generated gRPC stubs of proto/scenegrasp/v2/planner.proto (scripts/gen_proto.sh); do not edit."""' > "$OUT/__init__.py"
rm -rf "$tmp"
