# softarm_ros: `make demo` and `make test` work on a fresh machine (they create .venv).
SHELL := /bin/bash
PYTHON ?= python3
VENV ?= .venv
PY := $(VENV)/bin/python
STAMP := $(VENV)/.installed-stamp
PYTEST_ARGS ?=

# Network rule: DDS discovery stays on 127.0.0.1 for every process started from here.
# No fixed ROS_DOMAIN_ID: the tests (conftest.py), `softarm demo` and `softarm bench` each pick
# a private one unless you set it, so concurrent runs on one machine never see each other.
export ROS_AUTOMATIC_DISCOVERY_RANGE := LOCALHOST

.PHONY: all venv demo test test-fast test-stress check-install bench lint clean

all: test

$(STAMP): setup.py setup.cfg package.xml
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -e '.[ros,plot,test]'
	# The ament linters walk the package directory and colcon crawls it for package.xml
	# files (the ROS wheels install some into the venv): both skip a marked folder.
	touch $(VENV)/AMENT_IGNORE $(VENV)/COLCON_IGNORE
	touch $(STAMP)

venv: $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/softarm demo

# The suite in two parts: most of it on two workers (pytest-xdist; its tests wait on real time
# far more than they compute: ~11 min instead of ~22), then, alone, the tests marked `solo`:
# they load the machine on purpose or calibrate against its speed. Exit status 5 (no test
# collected in a part, e.g. PYTEST_ARGS naming one file) is not a failure.
test: $(STAMP)
	$(PY) -m pytest -n 2 -m 'not solo' $(PYTEST_ARGS); rc=$$?; [ $$rc = 0 ] || [ $$rc = 5 ] || exit $$rc
	$(PY) -m pytest -m solo $(PYTEST_ARGS); rc=$$?; [ $$rc = 0 ] || [ $$rc = 5 ] || exit $$rc

# The fast tier: no ROS, no pty, no firmware, nothing slow (test/conftest.py marks each test
# from what it does). Its modules do not import rclpy, so it also runs without ROS installed.
# Its few timing checks count processor time or allow seconds, so it runs on two workers
# (pytest-xdist): ~70 s on the 2-core machine instead of ~140 s.
test-fast: $(STAMP)
	$(PY) -m pytest -n 2 -m 'not ros and not hardware and not firmware and not slow' $(PYTEST_ARGS)

# The suite on a busy machine: two CPU-burning processes run beside it for its whole length
# (on the 2-core machine every core is contended). Wall-clock tests state the machine condition
# their bounds assume; they hold here too.
test-stress: $(STAMP)
	$(PY) -m softarm_ros.bench._load burn --count 2 -- $(PY) -m pytest $(PYTEST_ARGS)

# Every install route a user takes, from outside the source tree: a plain wheel in a fresh
# venv, colcon build and colcon build --symlink-install (colcon from PyPI). No .venv needed.
check-install:
	bash .ci/check_install

bench: $(STAMP)
	$(VENV)/bin/softarm bench

# ruff is the quick check (ruff.toml follows the ament linters); test_flake8.py and
# test_pep257.py run ament_flake8 and ament_pep257 themselves, as colcon test does.
lint: $(STAMP)
	$(PY) -m ruff check .
	$(PY) -m pytest -q -p no:cacheprovider test/test_flake8.py test/test_pep257.py

clean:
	rm -rf $(VENV) build *.egg-info .pytest_cache
