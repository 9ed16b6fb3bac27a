# The README's two commands. Each sets up .venv from scratch when needed and reinstalls the
# package only when pyproject.toml changed (the stamp file records the last install).
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed-stamp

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
