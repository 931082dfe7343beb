#!/usr/bin/env bash
# The test command of the README: the linter and formatter check (ruff, configured in pyproject.toml), then the tests.
# --fast: leave out the robot, browser, fuzz, slow, container and research tests (markers in pyproject.toml), the
# development loop's quick check of core, api and client logic; other arguments go to pytest.
set -euo pipefail
cd "$(dirname "$0")/.."
export MUJOCO_GL=${MUJOCO_GL:-egl}
.venv/bin/ruff check service client tests scripts research
.venv/bin/ruff format --check -q service client tests scripts research || { echo "ruff format would change the files above: run .venv/bin/ruff format service client tests scripts research"; exit 1; }
.venv/bin/pre-commit run --all-files large-files  # .pre-commit-config.yaml: no file over 1 MB outside the weights
if [ "${1:-}" = "--fast" ]; then
  shift
  exec .venv/bin/python -m pytest -q -m "not (robot or browser or fuzz or slow or container or research)" "$@"
fi
exec .venv/bin/python -m pytest -q "$@"
