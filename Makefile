# armlab: `make run` runs the main job on the simulated arm, `make test` runs every test.
# Both install what they need on first use (.venv from PyPI, then a colcon build).
SHELL := /bin/bash
VENV := .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.armlab-deps
BUILD_STAMP := install/.armlab-built
SOURCES := $(shell find src -type f \( -name '*.py' -o -name '*.xml' -o -name '*.cfg' -o -name '*.yaml' -o -name '*.urdf' \) -not -path '*/test/*' 2>/dev/null)
ROSENV := source tools/ros_env.sh && source install/setup.bash && export PATH="$(CURDIR)/$(VENV)/bin:$$PATH"
ARGS ?=

.PHONY: run test build venv bench clean lint study models

run: $(BUILD_STAMP)
	@$(ROSENV) && ros2 run arm_supervisor graph $(ARGS)

test: $(BUILD_STAMP)
	@$(ROSENV) && tools/in_netns.sh tools/run_tests.sh $(ARGS)

study: $(BUILD_STAMP)
	@$(ROSENV) && tools/in_netns.sh ros2 run arm_supervisor study $(ARGS)

# Re-identify the DBM models on the physics plant (bags/identify_physics) and install them as the
# graph's physics models (src/arm_supervisor/config/physics_models.yaml); docs/DBM.md.
models: $(BUILD_STAMP)
	@bags/make_bags.sh --identify-only

bench: $(BUILD_STAMP)
	@$(ROSENV) && tools/in_netns.sh $(PY) bench/run_all.py $(ARGS)

# The quality gates alone (ruff, ament_flake8, ament_pep257, mypy); `make test` runs them too.
lint: $(STAMP)
	@tools/lint.sh

venv: $(STAMP)

build: $(BUILD_STAMP)

$(STAMP): requirements.txt constraints.txt tools/bootstrap.sh tools/ros2
	@tools/bootstrap.sh
	@touch $@

$(BUILD_STAMP): $(STAMP) $(SOURCES)
	@echo "armlab: colcon build"; mkdir -p log
	@source $(VENV)/bin/activate && flock $(VENV)/.colcon.lock colcon --log-base log build --base-paths src \
	  --build-base build --install-base install --event-handlers console_cohesion- summary- \
	  > log/colcon-build.txt 2>&1 || { cat log/colcon-build.txt; exit 1; }
	@# Compile the numba SRIV kernels once (~20 s) and cache them, for the installed package (ros2
	@# run dbm_identify) and for the source tree (the tests import from src/), in parallel.
	@$(ROSENV) && { $(PY) -m arm_dbm_model.sriv_kernel & pid=$$!; \
	  PYTHONPATH="$(CURDIR)/src/arm_dbm_model:$$PYTHONPATH" $(PY) -m arm_dbm_model.sriv_kernel; rc=$$?; \
	  wait $$pid && [ $$rc = 0 ]; }
	@# The same for the physics plant's coupling kernel (arm_daq_bridge.sim_physics_kernel).
	@$(ROSENV) && { $(PY) -m arm_daq_bridge.sim_physics & pid=$$!; \
	  PYTHONPATH="$(CURDIR)/src/arm_daq_bridge:$(CURDIR)/src/arm_description:$$PYTHONPATH" \
	  $(PY) -m arm_daq_bridge.sim_physics; rc=$$?; wait $$pid && [ $$rc = 0 ]; }
	@touch $@

clean:
	rm -rf build install log
