# SMA damage-identification test rig: venv + colcon workspace + tests.
#
#   make test   build everything from scratch if needed, then run pytest
#   make test-numerics  the numerical and bag tests only (with OPENBLAS_CORETYPE=...: another
#               BLAS kernel set, docs/reproducibility.md)
#   make lint   ruff check and ruff format --check (ruff.toml)
#   make demo   build everything from scratch if needed, then run the paper campaign
#               (watch it in Foxglove on ws://localhost:8765; DEMO_VIEW=0: no live view)
#   make venv   only (re)build .venv and ros2_ws/install
#   make bags   re-record the sample bags in bags/
#   make clean  remove every generated file (.venv, ros2_ws/{build,install,log}, out/, caches)
#
# Stamp files make repeated calls cheap: pip only runs again when
# requirements.txt or a setup.py/setup.cfg changes, colcon only when that or a
# package.xml / config yaml changes.

SHELL := /bin/bash
.SHELLFLAGS := -euo pipefail -c
.DEFAULT_GOAL := venv
.DELETE_ON_ERROR:

PYTHON ?= python3
VENV := .venv
VENV_ABS := $(CURDIR)/$(VENV)
VPY := $(VENV)/bin/python
WS := ros2_ws
WS_INSTALL := $(CURDIR)/$(WS)/install
PKGS := sma_nodes sma_msgs_py

PIP_STAMP := $(VENV)/.stamp-requirements
COLCON_STAMP := $(WS)/install/.stamp-colcon

PKG_SETUP := $(foreach p,$(PKGS),$(p)/setup.py $(p)/setup.cfg)
PKG_META := $(foreach p,$(PKGS),$(p)/package.xml $(p)/resource/$(p)) \
	$(wildcard sma_nodes/sma_nodes/config/*.yaml)

# Nothing for the product: it finds its nodes in this checkout's colcon install and sets its
# own BLAS thread limit, so the suite and the demo run what a plain shell runs. The venv's bin
# on PATH is what the docs mean by `sma-rig` (README, Quick start).
RUN_ENV := PATH="$(VENV_ABS)/bin:$$PATH"

DEMO_CONFIG ?= sma_nodes/sma_nodes/config/paper.yaml
DEMO_OUT ?= out/paper
DEMO_SAMPLES ?= 10000
DEMO_RIGS ?= 3
DEMO_VIEW ?= 8765
PYTEST_ARGS ?=

NUMERIC_TESTS := tests/core tests/bag tests/test_sweep.py tests/test_pod.py tests/test_report.py

.PHONY: venv demo test test-numerics lint bags clean

venv: $(PIP_STAMP) $(COLCON_STAMP)

# One pip for every Python: an older one (Debian 12's venv starts with 23.0.1) installs the
# editable packages through the legacy `setup.py develop`, which honours setup.cfg's [develop]
# script_dir and puts sma-rig in .venv/lib/sma_nodes/ instead of .venv/bin/.
PIP_VERSION := 25.3

# editable_mode=compat puts sma_nodes/ and sma_msgs_py/ on sys.path via a .pth.
# The default (an import-hook finder that runs after the normal path search)
# loses to the ROS package dirs themselves whenever the repo root is on
# sys.path (`python -m pytest`, `python -c` run from here): `import sma_nodes`
# then finds ./sma_nodes/ (no __init__.py) as an empty namespace package.
$(PIP_STAMP): requirements.txt $(PKG_SETUP)
	@test -x $(VPY) || { echo "creating $(VENV) with $$($(PYTHON) --version)"; $(PYTHON) -m venv $(VENV); }
	$(VPY) -m pip install --disable-pip-version-check pip==$(PIP_VERSION)
	$(VPY) -m pip install --disable-pip-version-check -r requirements.txt
	$(VPY) -m pip install --disable-pip-version-check --no-deps --no-build-isolation \
		--config-settings editable_mode=compat -e sma_nodes -e sma_msgs_py
	test -x $(VENV)/bin/sma-rig
	touch $@

# colcon does not need AMENT_PREFIX_PATH to build pure ament_python packages;
# pointing it at the venv root only makes it warn that there is no local_setup.*.
$(COLCON_STAMP): $(PIP_STAMP) $(PKG_SETUP) $(PKG_META)
	cd $(WS) && env -u AMENT_PREFIX_PATH -u COLCON_PREFIX_PATH PATH="$(VENV_ABS)/bin:$$PATH" \
		OMP_NUM_THREADS=1 $(VENV_ABS)/bin/colcon build --symlink-install
	test -x $(WS)/install/sma_nodes/lib/sma_nodes/sma-rig
	touch $@

# The paper's campaign through the node graph (each rig 3 processes over DDS, sim
# time, bags recorded), at the paper's full 10,000 samples per trial; DEMO_SAMPLES
# overrides it (`make demo DEMO_SAMPLES=4000` for a shorter run). Three rigs share
# the trials: one rig's lockstep loop leaves a third of the 2 cores idle.
# DEMO_RIGS=1 runs one rig. The live view (Foxglove, docs/live_view.md) is on
# ws://localhost:$(DEMO_VIEW); DEMO_VIEW=0 turns it off.
demo: venv
	$(RUN_ENV) ROS_AUTOMATIC_DISCOVERY_RANGE=$${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST} \
		$(VENV)/bin/sma-rig campaign --graph --config $(DEMO_CONFIG) --samples $(DEMO_SAMPLES) \
		--rigs $(DEMO_RIGS) --out $(DEMO_OUT) $(if $(filter 0,$(DEMO_VIEW)),,--view $(DEMO_VIEW))

# pytest exits 5 when it collects no test; make turns any non-zero into failure.
test: venv
	$(RUN_ENV) $(VPY) -m pytest $(PYTEST_ARGS)

test-numerics: venv
	$(RUN_ENV) $(VPY) -m pytest $(NUMERIC_TESTS) -m "not slow" $(PYTEST_ARGS)

lint: $(PIP_STAMP)
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .
	$(VENV)/bin/mypy

# re-record the sample bags in bags/ and their expected_results.json
bags: venv
	$(RUN_ENV) $(VPY) -m sma_nodes.campaign.sample_bags --out bags

clean:
	rm -rf $(VENV) $(WS)/build $(WS)/install $(WS)/log out .pytest_cache
	rm -rf $(foreach p,$(PKGS),$(p)/*.egg-info $(p)/build $(p)/dist)
	find . -path ./.git -prune -o -name __pycache__ -type d -prune -exec rm -rf {} +
