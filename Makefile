# Two commands on a fresh clone: `make test` and `make demo`. Each does every set-up step itself
# (venv from the lock, colcon build of the packages, environment) and skips what is already done.

SHELL := /bin/bash
.SHELLFLAGS := -o pipefail -ec
.DEFAULT_GOAL := help

PYTHON ?= python3
VENV := .venv
ROOT := $(abspath .)
STAMPS := .stamps
BIN := $(VENV)/bin
OUT ?= out/demo

# The environment every ROS step needs (see docs of ROS2-PIP recipe in the README): the venv is the
# ROS prefix; discovery stays on this machine.
ROS_ENV := AMENT_PREFIX_PATH=$(ROOT)/$(VENV) CMAKE_PREFIX_PATH=$(ROOT)/$(VENV) \
	PATH=$(ROOT)/$(BIN):$$PATH ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST

# pip prints a warning per package for this machine's optional local indexes; they are noise.
PIP_FILTER := sed '/is ignored: it is neither a file nor a directory/d'

MSG_SOURCES := $(wildcard msg_defs/msg/*.msg msg_defs/srv/*.srv) msg_defs/CMakeLists.txt msg_defs/package.xml \
	$(wildcard msg_defs/cmake/*.cmake msg_defs/compat/*/msg/*.msg msg_defs/compat/*/CMakeLists.txt msg_defs/compat/*/package.xml)

.PHONY: help venv build test test-fast demo bench lint lock clean distclean

help:
	@echo "make test    set up (venv, colcon build) and run the test suite"
	@echo "make test-fast  the fast lane: ruff, then the ROS-free units and the pure loop (~1 min)"
	@echo "make demo    set up and run the demo: closed loop on sample:jacksboro, bag + report in $(OUT)"
	@echo "make bench   run the benchmarks (prints figures and ratios)"
	@echo "make lint    ruff and mypy on the project"
	@echo "make lock    regenerate constraints.txt from the current venv"
	@echo "make clean   remove build/, install/, log/ (keeps the venv)"

$(STAMPS)/venv: requirements.txt constraints.txt
	@scripts/check_platform.sh $(PYTHON)
	@mkdir -p $(STAMPS)
	@echo ">> creating $(VENV) and installing the locked dependencies (first run: ~2 min)"
	@test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	@$(BIN)/python -m pip install -q --disable-pip-version-check -r requirements.txt -c constraints.txt 2>&1 | $(PIP_FILTER)
	@touch $@

venv: $(STAMPS)/venv

$(STAMPS)/build: $(STAMPS)/venv $(MSG_SOURCES) setup.py setup.cfg package.xml colcon_defaults.yaml \
		scripts/underlay_packages.py
	@# msg_defs/compat (grid_map_msgs, tf2_msgs) steps aside where the underlay has the real packages.
	@skip="$$($(ROS_ENV) $(BIN)/python scripts/underlay_packages.py)"; \
		echo ">> colcon build (terrain_mapping_msgs, terrain_mapping, compat messages$${skip:+; the underlay provides: $$skip})"; \
		$(ROS_ENV) $(BIN)/colcon --log-base log build --symlink-install $${skip:+--packages-skip $$skip} \
		--event-handlers console_cohesion- status- --cmake-args -DBUILD_TESTING=OFF 2>&1 \
		| sed "/doesn't contain any 'local_setup/d"
	@$(BIN)/python scripts/link_workspace.py
	@$(BIN)/python -m pip install -q --disable-pip-version-check --no-deps --no-build-isolation -e . 2>&1 | $(PIP_FILTER)
	@# Fill numba's caches (terrain_mapping/core/, radar_sim/__pycache__) so the first scan of a run compiles nothing.
	@$(BIN)/python -m terrain_mapping.core.warmup
	@$(BIN)/python -m radar_sim.warmup
	@# setup.cfg sends console scripts to lib/terrain_mapping/ (where `ros2 run` looks); expose them in the venv too.
	@for exe in $(VENV)/lib/terrain_mapping/*; do ln -sf "$(ROOT)/$$exe" $(BIN)/; done
	@touch $@

build: $(STAMPS)/build

test: $(STAMPS)/build
	@$(BIN)/ruff check --quiet . && echo "ruff: all checks passed"
	@$(BIN)/mypy
	@# pytest exits 5 when it collected nothing: a suite that ran no test has failed.
	@rc=0; $(ROS_ENV) $(BIN)/python -m pytest -q test $(PYTEST_ARGS) || rc=$$?; \
		if [ $$rc -eq 5 ]; then echo "error: no tests ran" >&2; exit 1; fi; exit $$rc

# The fast lane: the ROS-free rooms' units and the pure closed loop, plus the house rules. The nodes, the
# graph, bags, launch, sweeps, sorties, experiments and the robustness suites run in `make test` only.
FAST_TESTS := test/domain test/tiles test/core test/run test/report test/radar_sim test/scan_controller \
	test/test_layers.py test/test_call_style.py test/test_package_manifest.py \
	--ignore=test/radar_sim/test_radar_node.py --ignore=test/scan_controller/test_controller_node.py \
	--ignore=test/report/test_bag_views.py

test-fast: $(STAMPS)/build
	@$(BIN)/ruff check --quiet . && echo "ruff: all checks passed"
	@rc=0; $(ROS_ENV) $(BIN)/python -m pytest -q $(FAST_TESTS) $(PYTEST_ARGS) || rc=$$?; \
		if [ $$rc -eq 5 ]; then echo "error: no tests ran" >&2; exit 1; fi; exit $$rc

demo: $(STAMPS)/build
	@$(ROS_ENV) $(BIN)/terrain-mapping demo --out $(OUT)

bench: $(STAMPS)/build
	@for b in benchmarks/bench_*.py; do echo ">> $$b"; $(ROS_ENV) $(BIN)/python $$b; done

lint: $(STAMPS)/venv
	@$(BIN)/ruff check .
	@$(BIN)/mypy

lock: $(STAMPS)/venv
	@$(BIN)/python scripts/freeze_lock.py > constraints.txt
	@echo "constraints.txt regenerated"

clean:
	rm -rf build install log $(STAMPS)/build

distclean: clean
	rm -rf $(VENV) $(STAMPS)
