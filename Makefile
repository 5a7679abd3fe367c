# The README's two commands. Both work on a fresh machine with Python 3.11, pip and venv.
# Every install takes the locked, tested set of packages in constraints.txt.
PY ?= python3.11
VENV := .venv
BIN := $(VENV)/bin
LATEST := .venv-latest

.PHONY: demo test lint bench lock test-latest clean clean-cache

$(BIN)/rig: pyproject.toml constraints.txt
	$(PY) -m venv $(VENV)
	$(BIN)/pip install --quiet -c constraints.txt -e '.[dev]'
	touch $(BIN)/rig

## demo: set up, then run the main job: the demo protocol on the virtual robot, and its report
demo: $(BIN)/rig
	$(BIN)/rig run protocols/demo.yaml --report

## test: set up if needed, then run the whole test suite
test: $(BIN)/rig
	$(BIN)/ruff check --no-cache .
	$(BIN)/ruff format --no-cache --check .
	$(BIN)/pytest -q

## bench: every script in benchmarks/, into benchmarks/results.json (under 10 minutes on 2 cores)
bench: $(BIN)/rig
	$(BIN)/python -m benchmarks

## lock: re-resolve constraints.txt from pyproject.toml's ranges (then run make test on it)
lock: $(BIN)/rig
	$(BIN)/pip install --quiet -c constraints.txt uv
	$(BIN)/uv pip compile pyproject.toml --extra dev --python-version 3.11 \
		--python-platform linux --upgrade --no-header --annotation-style line -o constraints.in.txt
	{ echo "# The tested set: every package of the resolved dependency set (runtime and dev)."; \
	  echo "# Regenerate with 'make lock' (uv pip compile of pyproject.toml), then 'make test'."; \
	  cat constraints.in.txt; } > constraints.txt && rm constraints.in.txt

## test-latest: the newest releases pyproject.toml allows, in a venv of their own (not in CI)
test-latest:
	rm -rf $(LATEST)
	$(PY) -m venv $(LATEST)
	$(LATEST)/bin/pip install --quiet --upgrade -e '.[dev]'
	$(LATEST)/bin/pip list --format=freeze | grep -iE '^(numpy|scipy|numba|rerun-sdk|mcap|python-can|cantools)=='
	$(LATEST)/bin/pytest -q

## clean-cache: drop numba's compiled-function cache (sim_model/_jit.py also does, when a source changes)
clean-cache:
	find . -path ./$(VENV) -prune -o -path ./$(LATEST) -prune -o \( -name '*.nbi' -o -name '*.nbc' \) -print -exec rm -f {} +

clean:
	rm -rf $(VENV) $(LATEST) build *.egg-info
