# fleetcal — two commands set everything up: `make demo` (the quickstart) and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.DEFAULT_GOAL := help
.PHONY: help setup demo test fuzz restarts lint bench clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-8s %s\n", $$1, $$2}'

# One line per step, so a first install (a few minutes) never looks stuck.
$(STAMP): pyproject.toml setup.py
	@echo "[1/4] creating $(VENV) with $$($(PYTHON) --version)"
	@$(PYTHON) -m venv $(VENV)
	@echo "[2/4] upgrading pip"
	@$(BIN)/pip install --quiet --upgrade pip
	@# torch first, pinned. Which build comes depends on the index: the project's machines
	@# serve the CPU build; PyPI's Linux x86-64 wheel bundles CUDA (README: put the CPU
	@# build into the venv first and this step finds it installed).
	@echo "[3/4] installing torch 2.13.0, pinned (the largest download; CPU build: README)"
	@$(BIN)/pip install --quiet torch==2.13.0
	@echo "[4/4] installing fleetcal and its dependencies (MuJoCo, FCL, zenoh, rsl-rl, ...)"
	@$(BIN)/pip install --quiet -e '.[dev]'
	@touch $(STAMP)
	@echo "installed: $(BIN)/fleetcal ($$($(BIN)/fleetcal --version))"

setup: $(STAMP) ## create .venv and install fleetcal with its dependencies

demo: $(STAMP) ## run the quickstart scenario: table in the terminal, plots in runs/quickstart
	$(BIN)/fleetcal run scenarios/quickstart.yaml --out runs/quickstart

test: $(STAMP) ## lint, format check and the whole test suite (layering included)
	$(BIN)/ruff check fleetcal tests tools examples
	$(BIN)/ruff format --check fleetcal tests tools examples
	@# Tests that drive Ray in-process run in a pytest process of their own: a Ray driver that
	@# loses its raylet exits at once, and it must not take the rest of the suite with it. On
	@# a loaded 2-core machine that happens about once in a few runs (Ray's own "Tried to
	@# complete task that was not pending" check, twice in a row once), so they get two reruns;
	@# a real failure fails all three times.
	@# The rest runs on one pytest-xdist worker per core (at most 4): about 12 minutes on 2
	@# cores, against 18 in one process. Fleet tests take ports of their worker's own residue.
	$(BIN)/python -m pytest -m "not ray" -n auto --maxprocesses 4
	$(BIN)/python -m pytest -m ray || { echo "the Ray tests' process failed; running them once more"; $(BIN)/python -m pytest -m ray; } || { echo "failed again; a last time"; $(BIN)/python -m pytest -m ray; }

fuzz: $(STAMP) ## 100k fuzz examples per parser (codec, scenario and robot files)
	FLEETCAL_FUZZ_EXAMPLES=100000 $(BIN)/python -m pytest tests/fuzz -p no:cacheprovider --timeout 0

restarts: $(STAMP) ## the 20-kill coordinator restart test (make test runs 8 kills)
	FLEETCAL_KILLS=20 $(BIN)/python -m pytest tests/fleet/test_restarts.py -p no:cacheprovider -s

lint: $(STAMP) ## ruff check and format check
	$(BIN)/ruff check fleetcal tests tools examples
	$(BIN)/ruff format --check fleetcal tests tools examples

bench: $(STAMP) ## core, cell and fleet scaling benchmarks into runs/bench
	$(BIN)/fleetcal bench core --out runs/bench
	$(BIN)/fleetcal bench cell --out runs/bench
	$(BIN)/fleetcal bench fleet --out runs/bench

clean: ## remove run outputs (runs/, where every command writes by default) and caches; keeps .venv
	rm -rf runs build dist .pytest_cache .ruff_cache
