# The README's commands. Each sets up .venv from scratch when needed and reinstalls the
# package only when pyproject.toml changed (the stamp files record the last installs).
PYTHON ?= python3
VENV := .venv
STAMP := $(VENV)/.installed-stamp
DOCS_STAMP := $(VENV)/.docs-installed-stamp

# Single-threaded BLAS: the NMPC's many small products are slower threaded on 2 shared cores
# (measured: one 372x90 product 50x slower under load), and results stay reproducible.
export OPENBLAS_NUM_THREADS ?= 1

.PHONY: run test docs

$(STAMP): pyproject.toml
	test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	$(VENV)/bin/python -m pip install -q --upgrade pip
	$(VENV)/bin/python -m pip install -q -e ".[test]"
	touch $(STAMP)

run: $(STAMP)
	$(VENV)/bin/slung-drake run waypoint_square --controller both

# Ruff, the package's layers (import-linter: docs/architecture.md), then the suite on every
# core (at most 4, pytest-xdist), one test file per worker at a time, so that a file's
# module-scoped flights are flown once (1,661 tests: 110 s on a 2-core machine once the
# kernels are compiled; a fresh clone compiles them first).
test: $(STAMP)
	$(VENV)/bin/ruff check slung_drake tests benchmarks scenarios sweeps
	$(VENV)/bin/lint-imports
	$(VENV)/bin/python -m pytest -n auto --maxprocesses 4 --dist loadfile

# The docs extra (nbclient, ipykernel) executes the notebooks; it is not a runtime dependency.
$(DOCS_STAMP): $(STAMP)
	$(VENV)/bin/python -m pip install -q -e ".[test,docs]"
	touch $(DOCS_STAMP)

# Regenerate every generated document and picture: the notebooks executed in place with their
# outputs, docs/attitude_loop.md, docs/diagram.svg (needs Graphviz dot) and the README's
# scenario pictures. Not docs/compare.md: that is `slung-drake compare` (all four scenarios).
docs: $(DOCS_STAMP)
	$(VENV)/bin/python -m slung_drake.report.docs notebooks
	$(VENV)/bin/python -m slung_drake.report.loop_analysis docs/attitude_loop.md
	@if command -v dot >/dev/null 2>&1; then \
		$(VENV)/bin/python -m slung_drake.report.diagram_figure; \
	else \
		echo "make docs: Graphviz 'dot' not found, docs/diagram.svg not redrawn (apt-get install graphviz)"; \
	fi
	$(VENV)/bin/python -m slung_drake.report.docs pictures
