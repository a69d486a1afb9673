# The two commands: `make run` (reproduce the paper's experiments) and `make test`.
# Both bootstrap .venv on a fresh machine.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test build validate bench robust clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

build: $(STAMP)
	$(VENV)/bin/usmforce build

validate: build
	$(VENV)/bin/usmforce validate

# the tests in one worker process per core (pytest-xdist); `pytest -p no:xdist` runs them in one process;
# tests/fmu/test_validate_flavours.py runs `usmforce validate` on every built FMU
test: build
	$(PY) -m pytest -q -n auto

# the suite writes its tables and figures (results/paper/table2_0.5Hz.png is the README's picture)
run: build
	$(VENV)/bin/usmforce suite paper --workers 2

# every build output: the FMUs (both flavours, also those of removed controllers), the .ssp archive and its
# FMU copies, results, wheel builds; the committed SSD/.ssv sources stay
clean:
	rm -rf fmus build dist results ssp/usmforce.ssp ssp/resources/*.fmu ssp/native ssp/fmi3 *.egg-info

bench: build
	$(VENV)/bin/usmforce bench

robust: build
	$(VENV)/bin/usmforce robust
