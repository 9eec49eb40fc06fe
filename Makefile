# lesc — two entry points: `make run` (set up + main job) and `make test` (set up + tests).
PY ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: setup run test lint bench clean

$(STAMP): pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	# torch==2.13.0 (CPU build from this machine's disk) first, so nothing pulls a CUDA build
	$(BIN)/pip install --quiet torch==2.13.0
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(STAMP)

setup: $(STAMP)

# The main job: a local cluster on loopback (router, learner, planner, 2 actors, evaluator).
RUN_DIR ?= runs/quickstart-s$(SEED)
STEPS ?= 30000
SEED ?= 0
run: $(STAMP)
	$(BIN)/lesc train --env lesc/PointMaze-v0 --preset lesc --actors 2 --max-env-steps $(STEPS) \
	  --seed $(SEED) --run-dir $(RUN_DIR) --config configs/quickstart.yaml

# Tests in parallel, one worker per core (TEST_WORKERS=0: in this process), each file on one worker so a
# file's shared cluster starts once and its tests keep their order.
TEST_WORKERS ?= auto
test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/pytest -q -p no:cacheprovider -n $(TEST_WORKERS) --dist loadfile

bench: $(STAMP)
	$(BIN)/python bench/env_speed.py
	$(BIN)/python bench/learner_speed.py

clean:
	rm -rf $(VENV) runs .pytest_cache .ruff_cache
