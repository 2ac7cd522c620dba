# Set-up and everyday commands. Every target that needs the virtual environment depends on `install`.
PY      ?= python3
VENV    := .venv
BIN     := $(VENV)/bin
STAMP   := $(VENV)/.installed
TORCH   := torch==2.13.0
export OMP_WAIT_POLICY ?= PASSIVE
export MUJOCO_GL ?= egl

.PHONY: install test soak demo report ui bench lint clean

install: $(STAMP)

# CPU torch first (this machine's disk holds torch 2.13.0, so pip takes it from there instead of
# downloading a CUDA build), then the package editable with its extras. Re-runs only when
# pyproject.toml changes.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PY) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q $(TORCH)
	$(BIN)/python -m pip install -q -e ".[dev,ray,warp]"
	touch $(STAMP)

# Two pytest workers: most tests wait on single-threaded process start-up (sweep drivers, workers,
# servers), so two at a time use the second core (10:31 -> 7:20 on the 2-core machine). loadgroup keeps
# each xdist_group (the warp parity tests: one kernel compile) on one worker.
test: install
	$(BIN)/pytest -q -rs -n 2 --dist loadgroup -m "not soak"

soak: install
	$(BIN)/pytest -q -rs -m soak

demo: install
	$(BIN)/caiman sweep smoke --workers 2
	$(BIN)/caiman report smoke

report: install
	$(BIN)/caiman report --all

ui: install
	$(BIN)/caiman ui

bench: install
	$(BIN)/caiman bench env
	$(BIN)/caiman bench cai
	CAIMAN_LOWLEVEL_POLICY=$${CAIMAN_LOWLEVEL_POLICY:-reports/lowlevel-go2/policy.pt} $(BIN)/caiman bench robot

lint: install
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .
	$(BIN)/lint-imports

clean:
	rm -rf $(VENV) .pytest_cache .ruff_cache
