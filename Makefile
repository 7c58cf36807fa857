# The two commands of the README. Each creates .venv on first use and installs pinned versions.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed
# `make demo` fans simulate, then the trainings, evaluations and drives, out over one Ray worker per
# core (results are identical to one worker's); `make demo WORKERS=1` runs it in this process, without Ray.
WORKERS ?= $(shell nproc 2>/dev/null || echo 1)

.PHONY: demo test lint bench clean clean-cache

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev,bench,tensorboard,ros,ray]'
	touch $(STAMP)

demo: $(STAMP)  ## the main job: simulate, train, evaluate, drive the courses, report; then the planner benchmark
	$(BIN)/riskmap demo --preset demo --workers $(WORKERS) --out runs/demo
	$(BIN)/riskmap bench mppi --out runs/demo/bench-mppi.json

test: $(STAMP) lint  ## lint, format check, type check, then the tests
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests
	$(BIN)/mypy

bench: $(STAMP)  ## the one-process benchmarks, JSON into benchmarks/ (bench fanout, bench ddp: by hand)
	$(BIN)/riskmap bench mppi
	$(BIN)/riskmap bench mapping
	$(BIN)/riskmap bench sim
	$(BIN)/riskmap bench train
	$(BIN)/riskmap bench ingest
	$(BIN)/riskmap bench costmap

clean: clean-cache
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache

clean-cache:  ## numba caches compiled kernels by their own file only: clear after editing model.py or random.py
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete
