# drumrheo: two commands on a fresh machine.
#   make demo  - set-up, then the embedded default case end to end
#   make test  - set-up, then the whole test suite (real LIGGGHTS included)
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
SUDO  := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
DEB_PACKAGES := liggghts openmpi-bin slurm-wlm munge libpmix-dev

.PHONY: setup deb venv demo test bench clean

setup: deb venv

deb:
	@if ! command -v liggghts >/dev/null || ! command -v mpirun >/dev/null || \
	    ! dpkg -s slurm-wlm munge libpmix-dev >/dev/null 2>&1; then \
	  echo "installing Debian packages: $(DEB_PACKAGES)"; \
	  $(SUDO) apt-get update -qq && \
	  DEBIAN_FRONTEND=noninteractive $(SUDO) apt-get install -y -qq --no-install-recommends $(DEB_PACKAGES); \
	fi

venv: $(VENV)/.installed

$(VENV)/.installed: pyproject.toml
	python3 -m venv $(VENV)
	$(VENV)/bin/pip install -q --upgrade pip
	$(VENV)/bin/pip install -q -e '.[test]'
	touch $@

demo: setup
	$(VENV)/bin/drumrheo demo

test: setup
	$(PY) -m pytest -q -p no:cacheprovider tests

bench: setup
	$(VENV)/bin/drumrheo bench continuum
	$(VENV)/bin/drumrheo bench tracker
	$(VENV)/bin/drumrheo bench dem

clean:
	rm -rf $(VENV) build *.egg-info
