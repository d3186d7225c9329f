# One command per task. Each creates .venv and installs everything on first use.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

RUN ?= runs/default
# The default setup, the fastest measured (docs/benchmark.md): course-style DDPG on the shared view,
# the TennisShared-v0 entry of zoo_configs/ddpg.yml (python -m sb3_tennis.train's default too).
SETUP ?= --view shared --algo ddpg

.PHONY: setup train demo test test-quick lint format bench clean

setup: $(STAMP)

# torch first, pinned to the CPU build that lies on this machine's disk: a plain `torch`
# requirement on a fresh venv would pull a multi-GB CUDA build. pyproject.toml keeps a loose bound.
$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q torch==2.13.0
	$(BIN)/pip install -q -e ".[train,bench,test]"
	touch $(STAMP)

train: $(STAMP)  ## the default setup until solved: model, scores.csv/png, TensorBoard, a GIF, in $(RUN)
	$(BIN)/python -m sb3_tennis.train $(SETUP) --out $(RUN)
	$(BIN)/python -m sb3_tennis.evaluate $(RUN) --video $(RUN)/match.gif --video-steps 300

demo: $(STAMP)  ## a rendered match of two random rackets, written to match.gif
	$(BIN)/python -m sb3_tennis.video --out match.gif --episodes 3 --overwrite

test: $(STAMP)  ## lint, then the test suite
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/python -m pytest -q

test-quick: $(STAMP)  ## the tests not marked slow: the quick loop while editing
	$(BIN)/python -m pytest -q -m "not slow"

lint: $(STAMP)
	$(BIN)/ruff check .

format: $(STAMP)
	$(BIN)/ruff format .
	$(BIN)/ruff check --fix .

bench: $(STAMP)  ## environment throughput, shared VecEnv vs SuperSuit, MADDPG vs TD3 step cost
	$(BIN)/python benchmarks/throughput.py
	$(BIN)/python benchmarks/views.py
	$(BIN)/python benchmarks/maddpg_speed.py

clean:
	rm -rf $(VENV) build *.egg-info
