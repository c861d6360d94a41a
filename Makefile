# fleetcal — two commands set everything up: `make demo` (the quickstart) and `make test`.
PYTHON ?= python3
VENV   ?= .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.DEFAULT_GOAL := help
.PHONY: help setup demo test lint bench clean

help: ## list the targets
	@grep -E '^[a-z-]+:.*## ' $(MAKEFILE_LIST) | awk -F':.*## ' '{printf "  make %-8s %s\n", $$1, $$2}'

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# CPU torch first, pinned: a plain `torch` requirement would pull a multi-GB CUDA build.
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

setup: $(STAMP) ## create .venv and install fleetcal with its dependencies

demo: $(STAMP) ## run the quickstart scenario: table in the terminal, plots in runs/quickstart
	$(BIN)/fleetcal run scenarios/quickstart.yaml --out runs/quickstart

test: $(STAMP) ## lint, format check and the whole test suite (layering included)
	$(BIN)/ruff check fleetcal tests tools
	$(BIN)/ruff format --check fleetcal tests tools
	$(BIN)/python -m pytest

lint: $(STAMP) ## ruff check and format check
	$(BIN)/ruff check fleetcal tests tools
	$(BIN)/ruff format --check fleetcal tests tools

bench: $(STAMP) ## core, cell and fleet scaling benchmarks into runs/bench
	$(BIN)/fleetcal bench core --out runs/bench
	$(BIN)/fleetcal bench cell --out runs/bench
	$(BIN)/fleetcal bench fleet --out runs/bench

clean: ## remove run outputs and caches (keeps .venv)
	rm -rf runs .pytest_cache .ruff_cache
