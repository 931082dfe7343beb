#!/usr/bin/env bash
# The test command of the README: the linter (ruff, configured in pyproject.toml), then the tests.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl}
.venv/bin/ruff check service client tests scripts
exec .venv/bin/python -m pytest -q "$@"
