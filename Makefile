# The README's two commands. Both work on a fresh machine with Python 3.11, pip and venv.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin

.PHONY: demo test lint bench clean

$(BIN)/rig: pyproject.toml
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet --upgrade pip
	$(BIN)/pip install --quiet -e '.[dev]'
	touch $(BIN)/rig

## demo: set up, then run the main job (the steady gait of both presets, until the runner lands)
demo: $(BIN)/rig
	$(BIN)/rig sim --preset model1
	$(BIN)/rig sim --preset model2

## test: set up if needed, then run the whole test suite
test: $(BIN)/rig
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/pytest -q

bench: $(BIN)/rig
	$(BIN)/python benchmarks/sim_speed.py

clean:
	rm -rf $(VENV) build *.egg-info
