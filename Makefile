# drumrheo: two commands on a fresh machine.
#   make demo  - set-up, then the embedded default case end to end
#   make test  - set-up, then the whole test suite (real LIGGGHTS included)
SHELL := /bin/bash
VENV  := .venv
PY    := $(VENV)/bin/python
SUDO  := $(shell [ "$$(id -u)" = 0 ] || echo sudo)
# gcc, python3-dev: to build the continuum's AOT kernels (continuum/aot.py)
DEB_PACKAGES := liggghts openmpi-bin slurm-wlm munge libpmix-dev gcc python3-dev

.PHONY: setup deb venv aot demo test bench clean

setup: deb venv aot

deb:
	@if ! command -v liggghts >/dev/null || ! command -v mpirun >/dev/null || \
	    ! dpkg -s slurm-wlm munge libpmix-dev gcc python3-dev >/dev/null 2>&1; then \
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

# The continuum kernels compiled ahead of time (continuum/aot.py): a fresh process's first
# curve then skips numba's run-time set-up. Rebuilt when their source changes; if the build fails
# the numba JIT kernels (cached) are used.
aot: continuum/_aot_kernels.digest

continuum/_aot_kernels.digest: continuum/periodic.py continuum/discretize.py continuum/bdf.py continuum/aot.py continuum/aot_build.py $(VENV)/.installed
	$(PY) -m continuum.aot_build || echo "AOT build failed: the numba JIT kernels are used"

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
