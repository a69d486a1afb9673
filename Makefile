# The commands: `make run` (reproduce the paper's experiments), `make test` (every test) and `make check` (the fast
# tier for the inner loop). Each bootstraps .venv on a fresh machine.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: run test check build validate bench robust clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[test]'
	touch $(STAMP)

build: $(STAMP)
	$(VENV)/bin/usmforce build
	touch $(BUILT)

# what the FMUs and the compiled loop are built from: every target but `make build` builds again only when one
# of these is newer than the last build (`make build` always builds)
BUILT      := fmus/.built
FMU_INPUTS := pyproject.toml $(shell find fmu_runtime plant_fmu controller_fmu usmforce/builder usmforce/tools usmforce/ssp \
                usmforce/cosim/c usmforce/version.py -type f -not -path '*/__pycache__/*' 2>/dev/null)
$(BUILT): $(STAMP) $(FMU_INPUTS)
	$(VENV)/bin/usmforce build
	touch $@

validate: $(BUILT)
	$(VENV)/bin/usmforce validate

# the tests in one worker process per core (pytest-xdist); `pytest -p no:xdist` runs them in one process;
# tests/fmu/test_validate_flavours.py runs `usmforce validate` on every built FMU
test: $(BUILT)
	$(PY) -m pytest -q -n auto

# the fast tier: the cores, the FMUs, bit identity on this platform, the API; not the slow tier (`system`: whole
# co-simulations, command-line runs, fault injection, the wheel) nor the tests that need an emulator, a cross
# toolchain or a sanitizer (`platform`: Wine, qemu-user, the cross builds, ASan/UBSan, valgrind)
check: $(BUILT)
	$(PY) -m pytest -q -n auto -m "not system and not platform"

# the suite writes its tables and figures (results/paper/table2_0.5Hz.png is the README's picture)
run: $(BUILT)
	$(VENV)/bin/usmforce suite paper --workers 2

# every build output: the FMUs (both flavours, also those of removed controllers), the .ssp archive and its
# FMU copies, results, wheel builds; the committed SSD/.ssv sources stay
clean:
	rm -rf fmus build dist results ssp/usmforce.ssp ssp/resources/*.fmu ssp/native ssp/fmi3 *.egg-info

bench: $(BUILT)
	$(VENV)/bin/usmforce bench

robust: $(BUILT)
	$(VENV)/bin/usmforce robust
