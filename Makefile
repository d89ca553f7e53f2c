# Two commands do all set-up on a fresh machine: `make run` and `make test`.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
LOCK := requirements-lock.txt
CHROMIUM := /usr/bin/chromium
# `make test` runs ruff (lint and format check) and mypy (pyproject.toml [tool.mypy]; what is not
# typed yet is listed there, "typed next"), then the tests.

.PHONY: run test lint bench venv lock clean

# the test environment: the exact versions of the lock, then the package itself (editable)
$(STAMP): pyproject.toml $(LOCK)
	test -d $(VENV) || $(PY) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -r $(LOCK)
	$(BIN)/pip install -q --no-deps -e '.[test,lint]'
	$(BIN)/pip check
	touch $(STAMP)

venv: $(STAMP)

# re-resolve pyproject.toml's ranges in a scratch venv and write the exact versions
lock:
	rm -rf .venv-lock
	$(PY) -m venv .venv-lock
	.venv-lock/bin/pip install -q --upgrade pip
	.venv-lock/bin/pip install -q '.[test,lint]'
	( echo "# The tested environment, exact versions (make lock regenerates it from pyproject.toml)."; \
	  echo "# make venv installs these, then the package itself (editable, --no-deps)."; \
	  .venv-lock/bin/pip freeze --all --exclude-editable | grep -v -i -E '^(pip|awp[-_]console)(==| @)' ) > $(LOCK)
	rm -rf .venv-lock build

$(CHROMIUM):
	@echo "installing Debian chromium for the browser tests"
	@if [ "$$(id -u)" = 0 ]; then apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; \
	else sudo apt-get update -qq && sudo DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium; fi

run: $(STAMP)
	$(BIN)/awp-console serve

lint: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy

test: $(STAMP) $(CHROMIUM)
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/mypy
	$(BIN)/python -m pytest -q

bench: $(STAMP)
	$(BIN)/awp-console bench --json

clean:
	rm -rf $(VENV) build *.egg-info
