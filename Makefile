# tiltcan: two commands on a fresh machine.
#   make demo   venv + install + the live demo (about 20 s) with no hardware and no root
#   make test   venv + install with test extras + every test tier
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test test-unit bench venv clean docs-figure

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

$(STAMP): $(BIN)/python pyproject.toml
	$(BIN)/python -m pip install --quiet -e '.[test,plot]'
	touch $(STAMP)

venv: $(STAMP)

# The simulated rig played in real time on python-can's in-process virtual bus through
# the real daemon loop, the monitor watching; logs, table, figures in tiltcan-demo/.
demo: $(STAMP)
	$(BIN)/tiltcan demo --live

# The demo's figure shown by README.md and docs/: the offline demo (deterministic, seed 1).
DOCS_FIGURE_DIR := .docs-figure
docs-figure: $(STAMP)
	$(BIN)/tiltcan demo --seed 1 --seconds 20 -o $(DOCS_FIGURE_DIR) > /dev/null
	cp $(DOCS_FIGURE_DIR)/demo.png docs/demo.png
	cp $(DOCS_FIGURE_DIR)/figures/errors.png docs/demo-errors.png
	rm -rf $(DOCS_FIGURE_DIR)

# pytest exits 5 when it collected nothing: that is a failure here too.
test: $(STAMP)
	$(BIN)/python -m pytest tests; rc=$$?; \
	if [ $$rc -eq 5 ]; then echo "make test: pytest collected no tests" >&2; exit 1; fi; exit $$rc

test-unit: $(STAMP)
	$(BIN)/python -m pytest tests -m "not vcan and not systemd"

bench: $(STAMP)
	@set -e; for b in benchmarks/bench_*.py; do echo "== $$b"; $(BIN)/python $$b; done

clean:
	rm -rf $(VENV) build dist .pytest_cache tiltcan-demo $(DOCS_FIGURE_DIR)
