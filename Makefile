# lcil: `make record` records the default dataset, `make test` runs the tests.
# Each target creates the virtual environment first if it is missing.

SHELL := /bin/bash
VENV ?= .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

# Offline always: nothing may download models or data at run time.
export HF_HUB_OFFLINE := 1
# Headless rendering on the CPU (Mesa EGL); MUJOCO_GL=osmesa is the fallback.
export MUJOCO_GL ?= egl

.PHONY: record test bench venv clean-venv

venv: $(STAMP)

$(STAMP): pyproject.toml requirements.lock scripts/find-python312
	@python=$$(scripts/find-python312) || exit 1; \
	if [ ! -x $(BIN)/python ]; then echo "creating $(VENV) with $$python"; $$python -m venv $(VENV) || exit 1; fi
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -r requirements.lock
	$(BIN)/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation -e .
	@touch $(STAMP)

# Record the default dataset into datasets/lcil/pick_place (re-running appends).
record: $(STAMP)
	$(BIN)/lcil record $(ARGS)

test: $(STAMP)
	$(BIN)/python -m pytest $(PYTEST_ARGS)

# Benchmarks; results and the machine that produced them go into BENCHMARKS.md.
bench: $(STAMP)
	$(BIN)/lcil bench record --episodes 100 $(ARGS)

clean-venv:
	rm -rf $(VENV)
