# The README's two commands. Both work on a fresh machine with Python 3.11, pip and venv.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test lint bench clean clean-cache

$(BIN)/rig: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(BIN)/rig

## demo: set up, then run the main job: the demo protocol on the virtual robot, and its report
demo: $(BIN)/rig
	$(BIN)/rig run protocols/demo.yaml --report

## test: set up if needed, then run the whole test suite
test: $(BIN)/rig
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/pytest -q

bench: $(BIN)/rig
	$(BIN)/python benchmarks/sim_speed.py
	$(BIN)/python benchmarks/can_loop.py
	$(BIN)/python benchmarks/dashboard_jitter.py

## clean-cache: drop numba's compiled-function cache (it does not notice edits to callees)
clean-cache:
	find . -path ./$(VENV) -prune -o \( -name '*.nbi' -o -name '*.nbc' \) -print -exec rm -f {} +

clean:
	rm -rf $(VENV) build *.egg-info
