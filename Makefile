# Quick start: `make run` (set up and start the service), `make test` (set up and test;
# `make test-fast` skips the tests marked slow).
# Both install the hashed locks (tools/lock.sh makes them from pyproject.toml):
# requirements.lock (proute[all]) for run, requirements-dev.lock (proute[dev]) for test.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
RUN_STAMP := $(VENV)/.installed-run
STAMP := $(VENV)/.installed-dev
# --no-deps: a lock is the complete closure; --require-hashes: nothing unpinned gets in
PIP_LOCKED := $(BIN)/python -m pip install -q --require-hashes --no-deps

.PHONY: run test test-fast lint bench install clean browser lock

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip

$(RUN_STAMP): pyproject.toml requirements.lock | $(BIN)/python
	$(PIP_LOCKED) -r requirements.lock
	$(BIN)/python -m pip install -q --no-deps -e .
	$(BIN)/python -m pip check
	touch $(RUN_STAMP)

$(STAMP): pyproject.toml requirements-dev.lock | $(BIN)/python
	$(PIP_LOCKED) -r requirements-dev.lock
	$(BIN)/python -m pip install -q --no-deps -e .
	$(BIN)/python -m pip check
	touch $(STAMP) $(RUN_STAMP)

install: $(STAMP)

run: $(RUN_STAMP)
	$(BIN)/proute serve

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m mypy

# Debian's chromium for the viewer's browser test (tests/e2e skips, saying why, without it).
browser:
	@test -x /usr/bin/chromium || { apt-get update -qq && DEBIAN_FRONTEND=noninteractive \
		apt-get install -y -qq chromium; } || echo "chromium could not be installed: tests/e2e will skip"

test: lint browser
	$(BIN)/python -m pytest

# The edit-test loop: everything but the tests marked `slow` (over 5 s each on a 2-core
# machine under load; pyproject.toml registers the marker). `make test` still runs them all.
test-fast: lint browser
	$(BIN)/python -m pytest -m "not slow"

bench: $(STAMP)
	@for f in bench/*.py; do echo "== $$f"; $(BIN)/python $$f || exit 1; done

# Regenerate both locks after changing dependencies in pyproject.toml (tests/test_packaging.py
# fails until then).
lock: $(STAMP)
	$(BIN)/python -m pip install -q pip-tools
	tools/lock.sh

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache .mypy_cache
