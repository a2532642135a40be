# bevlab: every target that needs the environment depends on .venv/.installed, which is
# rebuilt only when pyproject.toml changes. `make train` and `make test` set everything up.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed
DEVICE ?= cpu
PROFILE ?= quick
SWEEP ?= sequence_length
export WANDB_MODE ?= offline
export PYTHONHASHSEED := 0

.PHONY: install train test test-all test-gpu bench reproduce-tables audit calibrate sensitivity geometry sweep lint typecheck format preview clean

install: $(STAMP)

$(STAMP): pyproject.toml
	@test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[dev]'
	$(PY) -m pip install --quiet --no-deps 'nuscenes-devkit==1.2.0' 'kitti360scripts==1.0.0'  # tests read our fixtures with them
	@touch $(STAMP)

train: $(STAMP)
	$(PY) src/train.py $(ARGS)

test: $(STAMP)
	$(PY) -m pytest -q $(ARGS)

test-all: $(STAMP)
	$(PY) -m pytest -m "" -q $(ARGS)

# the device tests (tests/gpu); they need CUDA, so here no CUDA is an error, not a skip
test-gpu: $(STAMP)
	@$(PY) -c "import sys, torch; sys.exit(0 if torch.cuda.is_available() else 'make test-gpu: no CUDA device on this machine')"
	$(PY) -m pytest -m gpu -q $(ARGS)

bench: $(STAMP)
	$(PY) -m bevlab.bench --device $(DEVICE) $(ARGS)

preview: $(STAMP)
	$(PY) -m bevlab.world.preview $(ARGS)

reproduce-tables: $(STAMP)
	$(PY) -m bevlab.report --profile $(PROFILE) $(ARGS)

audit: $(STAMP)
	$(PY) -m bevlab.audit $(ARGS)

calibrate: $(STAMP)
	$(PY) -m bevlab.audit.calibration $(ARGS)

sensitivity: $(STAMP)
	$(PY) -m bevlab.audit.sensitivity $(ARGS)

geometry: $(STAMP)
	$(PY) -m bevlab.audit.geometry $(ARGS)

sweep: $(STAMP)
	$(PY) src/sweep.py sweep=$(SWEEP) $(ARGS)

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests
	$(VENV)/bin/ruff format --check src tests

# mypy on the packages [tool.mypy] names (pyproject.toml)
typecheck: $(STAMP)
	$(VENV)/bin/mypy

format: $(STAMP)
	$(VENV)/bin/ruff check --fix src tests
	$(VENV)/bin/ruff format src tests

clean:
	rm -rf $(VENV) outputs .pytest_cache .ruff_cache build *.egg-info src/*.egg-info
	find . -name __pycache__ -type d -prune -exec rm -rf {} +
