# The README's two commands. Each sets up .venv from scratch when needed and reinstalls the
# package only when pyproject.toml changed (the stamp file records the last install).
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed-stamp

# Single-threaded BLAS: the NMPC's many small products are slower threaded on 2 shared cores
# (measured: one 372x90 product 50x slower under load), and results stay reproducible.
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: run test

$(STAMP): pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q --upgrade pip
	$(VENV)/bin/python -m pip install -q -e ".[test]"
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/slung-drake run waypoint_square --controller both

test: $(STAMP)
	$(VENV)/bin/python -m pytest
