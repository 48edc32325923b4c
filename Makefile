# VOA-Grasp: the two entry points are `make demo` (a full simulated episode with its report)
# and `make test` (lint, types, the whole test suite). Both bootstrap on first use.
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
# ROS nodes in tests run in a private network namespace (scripts/netns_run.sh) on this domain.
export ROS_DOMAIN_ID ?= 77
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export ROS_LOG_DIR ?= $(CURDIR)/build/ros_log
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl
PYTEST_ARGS ?=
DEMO_ARGS ?=

.PHONY: setup test lint typecheck pytest test-durations demo freeze bench clean

setup:
	@bash scripts/bootstrap.sh

lint: setup
	$(VENV)/bin/ruff check .
	$(VENV)/bin/ruff format --check .

typecheck: setup
	$(VENV)/bin/mypy ros2_ws/src/voa_core/voa_core

# The suite runs as parallel shards, each in its own loopback-only network namespace and ROS
# domain (scripts/pytest_shards.sh; VOA_TEST_SHARDS=1 for one process).
pytest: setup
	bash scripts/pytest_shards.sh $(PY) $(PYTEST_ARGS)

# Refresh the stored test durations the shards are balanced by (one serial run).
test-durations: setup
	bash scripts/netns_run.sh $(PY) -m pytest -q --store-durations \
	  --durations-path tests/test_durations.json $(PYTEST_ARGS)

test: lint typecheck pytest

demo: setup
	bash scripts/netns_run.sh $(PY) -m voa_bringup.demo --out demo_out $(DEMO_ARGS)

bench: setup
	for b in bench/*.py; do echo "== $$b"; $(PY) $$b || exit 1; done

freeze:
	{ echo '# Frozen resolution of ros-jazzy.txt + python.txt + pyrender.txt (pip freeze). Regenerate with `make freeze`.'; \
	  $(VENV)/bin/pip freeze --exclude-editable | grep -v '^voa'; } > requirements/constraints.txt

clean:
	rm -rf build install log $(VENV)
