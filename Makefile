# The two commands of the README. Each creates .venv on first use and installs pinned versions.
PYTHON ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint bench clean clean-cache

$(STAMP): pyproject.toml constraints.txt
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV) || python3 -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -c constraints.txt -e '.[dev,bench,tensorboard]'
	touch $(STAMP)

DEMO := runs/demo
demo: $(STAMP)  ## the main job: simulate, train, evaluate (Table I), benchmark the planner
	$(BIN)/riskmap simulate --out $(DEMO)/data/train --preset demo
	$(BIN)/riskmap simulate --out $(DEMO)/data/test --preset demo --split test
	$(BIN)/riskmap dataset stats $(DEMO)/data/train
	$(BIN)/riskmap train --data $(DEMO)/data/train --model resnet --epochs 5 --out $(DEMO)/resnet --resume
	$(BIN)/riskmap train --data $(DEMO)/data/train --model resnet --epochs 1 --algo vi --out $(DEMO)/resnet-vi --resume
	$(BIN)/riskmap evaluate --run $(DEMO)/resnet --data $(DEMO)/data/test
	$(BIN)/riskmap evaluate --method occupancy --data $(DEMO)/data/test --out $(DEMO)/baselines
	$(BIN)/riskmap evaluate --method oracle --data $(DEMO)/data/test --out $(DEMO)/baselines
	$(BIN)/riskmap table --runs $(DEMO)/resnet $(DEMO)/resnet-vi $(DEMO)/baselines --out $(DEMO)/tables
	$(BIN)/riskmap bench mppi --out $(DEMO)/bench-mppi.json

test: $(STAMP) lint  ## lint, format check, type check, then the tests
	$(BIN)/python -m pytest -q

lint: $(STAMP)
	$(BIN)/ruff check src tests
	$(BIN)/ruff format --check src tests
	$(BIN)/mypy

bench: $(STAMP)  ## every benchmark, JSON into benchmarks/
	$(BIN)/riskmap bench mppi
	$(BIN)/riskmap bench mapping

clean: clean-cache
	rm -rf $(VENV) .pytest_cache .mypy_cache .ruff_cache

clean-cache:  ## numba caches compiled kernels by their own file only: clear after editing model.py or random.py
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete
