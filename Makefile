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

# dev, ray, rerun and sb3: `make test` (the CI) runs tests/test_evaluate_ray.py on a real local Ray instance,
# tests/test_replay.py reads a recorded episode back with rerun-sdk and tests/test_gym_env.py runs Stable-Baselines3.
$(VENV)/.installed-dev: $(VENV)/.installed
	$(BIN)/python -m pip install --quiet -e '.[dev,ray,rerun,sb3]'
	touch $@

install: $(VENV)/.installed
# Xvfb for tests/test_viewer.py (MuJoCo's viewer needs a display): installed only when missing, as root, with
# apt-get; never fails the build (without it those tests skip).
install-dev: $(VENV)/.installed-dev
	@command -v Xvfb >/dev/null 2>&1 || { [ "$$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 && \
	  DEBIAN_FRONTEND=noninteractive apt-get update -qq >/dev/null 2>&1 && \
	  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq xvfb >/dev/null 2>&1; } || \
	  echo "make install-dev: Xvfb is not installed (needs root and apt-get): the viewer tests will skip"

# The demo shows what the loop achieves: an episode that did less than asked exits 3 (the report says where),
# which the demo reports and accepts; any other failure fails it.
demo: install
	@$(BIN)/rosebot episode --seed $(SEED) --out runs/demo; rc=$$?; \
	if [ $$rc -eq 3 ]; then echo "make demo: the episode did less than asked (exit 3): see runs/demo/report.json"; \
	elif [ $$rc -ne 0 ]; then exit $$rc; fi

# One pytest worker a core (at most 4), a test file to a worker so that its module fixtures are built once.
test: install-dev
	$(BIN)/python -m pytest -q -n auto --maxprocesses=4 --dist loadfile

lint: install-dev
	$(BIN)/ruff check .

bench: install
	$(BIN)/rosebot bench --json runs/bench.json

clean:
	rm -rf runs build *.egg-info
