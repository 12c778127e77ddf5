# Two entry points that work on a fresh Debian machine (root or sudo):
#   make demo   installs LIGGGHTS + the package, runs the default case -> results/uniform_0p7mm_hertz/
#   make test   installs the same and runs the test suite (real LIGGGHTS included)
PYTHON ?= python3
VENV   ?= .venv
DEFAULT_CASE ?= decks/uniform_0p7mm_hertz/case.toml
SUDO := $(shell [ "$$(id -u)" = 0 ] || echo sudo)

.PHONY: demo test test-slow install liggghts venv decks bench reproduce clean

liggghts:
	@command -v liggghts >/dev/null 2>&1 || { \
	  echo "installing LIGGGHTS (Debian package liggghts)"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq liggghts openmpi-bin >/dev/null; }
	@command -v liggghts >/dev/null

$(VENV)/.installed: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	$(VENV)/bin/pip install -q -e ".[test]"
	touch $@

install: liggghts $(VENV)/.installed

demo: install
	$(VENV)/bin/liggghts-oedo run $(DEFAULT_CASE)

test: install
	$(VENV)/bin/python -m pytest -q

test-slow: install
	$(VENV)/bin/python -m pytest -q -m "slow or not slow"

decks: install
	$(VENV)/bin/liggghts-oedo render-decks

bench: install
	$(VENV)/bin/python bench/run.py

reproduce: install
	$(VENV)/bin/liggghts-oedo reproduce paper --jobs 2

clean:
	rm -rf runs .pytest_cache
