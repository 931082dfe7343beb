#!/usr/bin/env bash
# The full fuzz runs, each against its own loopback server (the test suite runs them small):
# schemathesis over the served OpenAPI document (EXAMPLES per operation and phase; every route,
# the plan routes with their documented request schema) and hypothesis-generated gRPC
# PlanRequests (GRPC_CASES), then bytes that are no PlanRequest. Both assert no 5xx / INTERNAL
# from the planner and a ready server afterwards; the output has schemathesis's case counts.
#   bash scripts/fuzz.sh [EXAMPLES, default 1000] [GRPC_CASES, default 10000]
set -euo pipefail
cd "$(dirname "$0")/.."
SCENEGRASP_FUZZ_EXAMPLES="${1:-1000}" SCENEGRASP_FUZZ_GRPC_CASES="${2:-10000}" \
    .venv/bin/python -m pytest -q -s -p no:cacheprovider --hypothesis-show-statistics tests/test_fuzz.py tests/test_grpc_fuzz.py
