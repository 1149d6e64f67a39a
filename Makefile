# apollo_blender: the two commands are `make demo` and `make test`. Both bootstrap their environments.
#
#   .venv         everything: core + ROS 2 Kilted wheels + bpy 5.0.1 + test tools (+ tf2_msgs built locally)
#   .venv-core    the core's own dependencies only: proves `pytest` runs the core without ROS or Blender
#   .venv-bpy45   core + bpy 4.5 LTS: the Blender layer's tests on a 4.x wheel
#   .venv-bpy42   core + bpy 4.2 LTS, the oldest Blender supported: the paper's listings, a replay and the add-on
#   .venv-apollo  the original apollo-toolbox-py (numpy 2): URDD compatibility tests talk to it through files
#
# Each environment is rebuilt only when its requirement files change (stamp files), so a second run spends
# well under 10 s on setup.

PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV := .venv
CORE_VENV := .venv-core
BPY45_VENV := .venv-bpy45
BPY42_VENV := .venv-bpy42
APOLLO_VENV := .venv-apollo
PIP_FLAGS := --quiet --disable-pip-version-check --no-input

# ROS network isolation: loopback only, a private domain and a temporary ROS_HOME (tests refine per process).
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_LOCALHOST_ONLY := 1
export ROS_STATIC_PEERS :=
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
export FASTDDS_DEFAULT_PROFILES_FILE := $(CURDIR)/apollo_blender_ros/fastdds_localhost.xml
export FASTRTPS_DEFAULT_PROFILES_FILE := $(FASTDDS_DEFAULT_PROFILES_FILE)
ifndef ROS_DOMAIN_ID
export ROS_DOMAIN_ID := $(shell $(PYTHON) -c "import random; print(random.randint(1, 101))")
endif
ifndef ROS_HOME
export ROS_HOME := $(shell mktemp -d -t apollo_ros_home_XXXXXX)
endif
export APOLLO_TOOLBOX_PYTHON := $(CURDIR)/$(APOLLO_VENV)/bin/python

.PHONY: all setup demo test lint typecheck pytest pytest-core pytest-bpy45 pytest-bpy42 bench gallery addon clean

all: test

setup: $(VENV)/.stamp $(CORE_VENV)/.stamp $(BPY45_VENV)/.stamp $(BPY42_VENV)/.stamp $(APOLLO_VENV)/.stamp

$(VENV)/.stamp: requirements/core.txt requirements/ros.txt requirements/rosidl.txt requirements/blender.txt requirements/render.txt requirements/dev.txt setup.py tools/build_tf2_msgs.sh
	@$(PYTHON) -c "import sys; sys.exit(0 if sys.version_info[:2] == (3, 11) else 'error: bpy wheels need CPython 3.11; set PYTHON=python3.11')"
	@echo "setup: $(VENV) (core + ROS 2 Kilted wheels + bpy + test tools)"
	@test -x $(VENV)/bin/python || $(PYTHON) -m venv $(VENV)
	@$(VENV)/bin/pip install $(PIP_FLAGS) --upgrade pip setuptools wheel
	@$(VENV)/bin/pip install $(PIP_FLAGS) -r requirements/core.txt -r requirements/ros.txt \
		-r requirements/blender.txt -r requirements/render.txt -r requirements/dev.txt
	@$(VENV)/bin/pip install $(PIP_FLAGS) --no-deps --no-build-isolation -e .
	@bash tools/build_tf2_msgs.sh $(VENV)
	@touch $@

$(CORE_VENV)/.stamp: requirements/core.txt requirements/dev.txt setup.py
	@echo "setup: $(CORE_VENV) (core dependencies only, no rclpy, no bpy)"
	@test -x $(CORE_VENV)/bin/python || $(PYTHON) -m venv $(CORE_VENV)
	@$(CORE_VENV)/bin/pip install $(PIP_FLAGS) --upgrade pip setuptools wheel
	@$(CORE_VENV)/bin/pip install $(PIP_FLAGS) -r requirements/core.txt $$(grep -E '^(pytest|hypothesis)==' requirements/dev.txt)
	@$(CORE_VENV)/bin/pip install $(PIP_FLAGS) --no-build-isolation -e .
	@touch $@

# .venv-bpy45 and .venv-bpy42: the core + the bpy wheel pinned in requirements/bpy45.txt or bpy42.txt
.venv-bpy%/.stamp: requirements/core.txt requirements/bpy%.txt requirements/dev.txt setup.py
	@echo "setup: $(@D) (core + $$(grep -E '^bpy==' requirements/bpy$*.txt))"
	@test -x $(@D)/bin/python || $(PYTHON) -m venv $(@D)
	@$(@D)/bin/pip install $(PIP_FLAGS) --upgrade pip setuptools wheel
	@$(@D)/bin/pip install $(PIP_FLAGS) -r requirements/core.txt -r requirements/bpy$*.txt \
		$$(grep -E '^(pytest|hypothesis)==' requirements/dev.txt)
	@$(@D)/bin/pip install $(PIP_FLAGS) --no-deps --no-build-isolation -e .
	@touch $@

$(APOLLO_VENV)/.stamp: requirements/apollo.txt
	@echo "setup: $(APOLLO_VENV) (original apollo-toolbox-py, for URDD compatibility tests)"
	@test -x $(APOLLO_VENV)/bin/python || $(PYTHON) -m venv $(APOLLO_VENV)
	@$(APOLLO_VENV)/bin/pip install $(PIP_FLAGS) -r requirements/apollo.txt
	@touch $@

demo: $(VENV)/.stamp
	$(VENV)/bin/apollo-blender demo

lint: $(VENV)/.stamp
	$(VENV)/bin/ruff check .

typecheck: $(VENV)/.stamp
	$(VENV)/bin/mypy

pytest: $(VENV)/.stamp $(APOLLO_VENV)/.stamp
	$(VENV)/bin/python -m pytest tests

pytest-core: $(CORE_VENV)/.stamp
	$(CORE_VENV)/bin/python -m pytest tests -p no:cacheprovider

pytest-bpy45: $(BPY45_VENV)/.stamp
	$(BPY45_VENV)/bin/python -m pytest tests/blender -p no:cacheprovider

# Blender 4.2 LTS: the paper's listings, replays and the add-on (the whole Blender layer runs on 5.0 and 4.5)
BPY42_TESTS := tests/blender/test_examples.py tests/blender/test_replay_scene.py tests/blender/test_addon.py \
	tests/blender/test_live_panel.py tests/blender/test_blender_compat.py tests/blender/test_readme_figure.py
pytest-bpy42: $(BPY42_VENV)/.stamp
	$(BPY42_VENV)/bin/python -m pytest $(BPY42_TESTS) -p no:cacheprovider

test: setup
	$(MAKE) --no-print-directory lint typecheck pytest pytest-core pytest-bpy45 pytest-bpy42

bench: $(VENV)/.stamp
	@for b in bench/*.py; do echo "== $$b"; $(VENV)/bin/python $$b || exit 1; done

gallery: $(VENV)/.stamp
	$(VENV)/bin/python examples/render_gallery.py

addon: $(VENV)/.stamp
	$(VENV)/bin/apollo-blender addon build

clean:
	rm -rf $(VENV) $(CORE_VENV) $(BPY45_VENV) $(BPY42_VENV) $(APOLLO_VENV) build *.egg-info .pytest_cache .mypy_cache .ruff_cache
