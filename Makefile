# Quick start: `make run` (install, migrate, serve) and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: run test lint bench clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e ".[dev]"
	touch $(STAMP)

run: $(STAMP)
	$(BIN)/python -m app serve

test: $(STAMP)
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check app planners tests bench
	$(BIN)/ruff format --check app planners tests bench
	$(BIN)/mypy app planners

bench: $(STAMP)
	$(BIN)/python -m bench.kinematics
	$(BIN)/python bench/meshes.py
	$(BIN)/python bench/planners.py
	$(BIN)/python bench/viewer.py

clean:
	rm -rf $(VENV) data/cache
