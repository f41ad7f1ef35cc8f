# hoil: every target sets up what it needs. `make test` and `make pretrain` work on a fresh machine.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.hoil-installed
TORCH_VERSION := 2.13.0

.PHONY: install test test-all bench clean

install: $(STAMP)

# Torch is installed first and pinned, so pip never pulls a multi-GB CUDA build as a dependency.
$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	@$(PY) -c "import torch, sys; sys.exit(torch.__version__.split('+')[0] != '$(TORCH_VERSION)')" 2>/dev/null \
		|| $(PY) -m pip install --quiet torch==$(TORCH_VERSION)
	$(PY) -m pip install --quiet -e '.[test]'
	@.ci/system-deps
	@touch $(STAMP)

test: install
	$(PY) -m pytest

test-all: install
	$(PY) -m pytest -m ''

bench: install
	$(PY) -m tests.bench --out bench.json

clean:
	rm -rf $(VENV) build dist *.egg-info .pytest_cache bench.json
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
