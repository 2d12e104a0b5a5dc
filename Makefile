# diesel_ros: every target creates .venv when missing and installs the pinned requirements.
# DDS stays on this host; each run locks a ROS_DOMAIN_ID of its own (diesel_ros/ros_env.py).

VENV   ?= .venv
PY     := $(VENV)/bin/python
PYTHON ?= python3
STAMP  := $(VENV)/.deps-installed

export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST
export RMW_IMPLEMENTATION := rmw_fastrtps_cpp
export AMENT_PREFIX_PATH := $(abspath $(VENV))
export PYTHONUNBUFFERED := 1
export MPLBACKEND := Agg

# Runs a command on a freshly locked, localhost-only ROS domain.
ROS := $(PY) -m diesel_ros.ros_env --

.PHONY: venv install test pytest fuzz soak demo bench lint model clean

$(STAMP): requirements.txt requirements.lock
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --disable-pip-version-check -r requirements.txt -c requirements.lock
	touch $(STAMP)

venv: $(STAMP)

# A real (non-editable) install, so data files and the ros2-run shims land in the prefix.
# setuptools builds into build/lib and never removes a file from there, so a module that
# moved or was deleted would still ship: the build tree goes first.
# The controller's numba kernels are compiled into their on-disk cache here, from / so
# that the installed copy is the one warmed: a node's first sample then loads them
# instead of compiling (about 20 s of CPU; diesel_ros/control/kernels_warm.py).
install: $(STAMP)
	rm -rf build
	$(PY) -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation --force-reinstall .
	cd / && $(abspath $(PY)) -m diesel_ros.control.kernels_warm

test: install
	$(ROS) $(PY) -m pytest -q test

# Tests of the working tree without reinstalling: make pytest T=test/identification
pytest: $(STAMP)
	$(ROS) $(PY) -m pytest -q $(T)

# Every parser of user input under generated input (test/fuzz, hypothesis): the same tests
# as make test runs with a fixed few hundred cases, here 15x as many and new ones each run.
fuzz: $(STAMP)
	DIESEL_FUZZ=fuzz $(ROS) $(PY) -m pytest -q test/fuzz --hypothesis-show-statistics $(T)

# The real-time loop (one process per node, recording a bag) for DURATION s of engine time
# beside one busy loop per core; soak.json and soak.png in SOAK_OUT (docs/FAULTS.md). Not CI.
DURATION ?= 1800
SOAK_OUT ?= runs/soak
soak: install
	$(ROS) $(PY) -m diesel_ros.system.soak --duration $(DURATION) --out $(SOAK_OUT) --force

# The default model that ships in the package (share/diesel_ros/models/default):
# identified from the shipped bags, written aside and swapped in only when complete.
model: install
	rm -rf models/default.tmp
	$(ROS) $(PY) -m diesel_ros identify bags/identification --validation bags/validation --out models/default.tmp --no-figures
	rm -rf models/default && mv models/default.tmp models/default

demo: install
	$(ROS) $(PY) -m diesel_ros demo --out runs/demo --force

# The launch start-up figure needs a ros2 command: on PATH (a ROS 2 install), or
# ROS2CLI_VENV=<a venv with ros2cli, launch and launch_ros, built from their sources (they
# are not on PyPI)>: this tree is reinstalled there first, its dependencies already in it
# (one `python -m pip install .` there beforehand).
ROS2CLI_VENV ?=
bench: install
ifneq ($(ROS2CLI_VENV),)
	rm -rf build
	$(ROS2CLI_VENV)/bin/python -m pip install --quiet --disable-pip-version-check --no-deps --no-build-isolation --force-reinstall .
	rm -rf build
endif
	$(if $(ROS2CLI_VENV),DIESEL_ROS_ROS2=$(abspath $(ROS2CLI_VENV))/bin/ros2) $(ROS) $(PY) -m diesel_ros.benchmarks --out docs/BENCHMARKS.md

# Style (ruff.toml) over the tree and types (mypy.ini) over the ROS-free core; both run
# before the target fails, so one pass shows every finding.
MYPY_CORE := diesel_ros/engine diesel_ros/signals diesel_ros/bag diesel_ros/nnsysid \
	diesel_ros/identification diesel_ros/fitting diesel_ros/progress.py \
	diesel_ros/control diesel_ros/topics.py diesel_ros/ros_env.py $(wildcard diesel_ros/fileformat.py) \
	diesel_ros/share.py diesel_ros/lockstep.py diesel_ros/interrupt.py diesel_ros/outputs.py \
	diesel_ros/lazy.py diesel_ros/fixed_order.py

lint: $(STAMP)
	@status=0; \
	echo "$(PY) -m ruff check ."; $(PY) -m ruff check . || status=1; \
	echo "$(PY) -m mypy $(MYPY_CORE)"; $(PY) -m mypy $(MYPY_CORE) || status=1; \
	exit $$status

clean:
	rm -rf build *.egg-info runs .pytest_cache
