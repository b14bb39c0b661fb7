# rosebot: the two set-up commands. Both create .venv when it is missing.
PY ?= python3
VENV := .venv
BIN := $(VENV)/bin
SEED ?= 0
export MUJOCO_GL ?= egl

.PHONY: install install-dev demo test lint bench clean

$(BIN)/python:
	$(PY) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# torch is pinned here: 2.13.0 is the CPU build this machine's pip can install without a CUDA download.
$(VENV)/.installed: $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet torch==2.13.0
	$(BIN)/python -m pip install --quiet -e .
	touch $@

# dev and the ray extra: `make test` (the CI) runs tests/test_evaluate_ray.py on a real local Ray instance.
$(VENV)/.installed-dev: $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e '.[dev,ray]'
	touch $@

install: $(VENV)/.installed
install-dev: $(VENV)/.installed-dev

demo: install
	$(BIN)/rosebot episode --seed $(SEED) --out runs/demo

test: install-dev
	$(BIN)/python -m pytest -q

lint: install-dev
	$(BIN)/ruff check .

bench: install
	$(BIN)/rosebot bench --json runs/bench.json

clean:
	rm -rf runs build *.egg-info
