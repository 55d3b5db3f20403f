#!/usr/bin/env bash
# Regenerate the hashed locks from pyproject.toml (pip-tools), then record which
# pyproject dependencies they were made from (tests/test_packaging.py checks both).
#   requirements.lock      runtime closure of proute[all] (make run, the Dockerfile)
#   requirements-dev.lock  proute[dev] (make test, CI)
# Usage: tools/lock.sh [--upgrade]   (needs `pip install pip-tools` in .venv)
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-.venv/bin/python}
compile() {  # extra, output
  "$PY" -m piptools compile -q --generate-hashes --strip-extras --no-emit-index-url \
    --no-emit-find-links --extra "$1" --output-file "$2" "${@:3}" pyproject.toml
  # the project itself (pulled in by its self-referencing extras) is installed from the
  # working tree, not from the lock
  "$PY" tools/lockstamp.py --strip-self "$2"
}
compile all requirements.lock "$@"
# the dev lock is constrained by the runtime one: both pin the same versions
compile dev requirements-dev.lock --constraint requirements.lock "$@"
# the build backend, for the Dockerfile's --no-build-isolation install
"$PY" -m piptools compile -q --allow-unsafe --generate-hashes --strip-extras \
  --no-emit-index-url --no-emit-find-links --output-file requirements-build.lock \
  tools/build-requirements.in "$@"
