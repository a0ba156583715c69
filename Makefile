# Set-up and entry points of sar. Every target bootstraps ./.venv from nothing and is idempotent.
SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
PY := $(VENV)/bin/python
# DDS stays on this host unless the user widens it (see README, "Talking to a real robot").
export ROS_AUTOMATIC_DISCOVERY_RANGE ?= LOCALHOST
export PYTHONDONTWRITEBYTECODE := 1

PACKAGES := sar_msgs_py sar_sim sar_agent
SOURCES := $(shell find $(PACKAGES) -name '*.py' -o -name '*.urdf' -o -name '*.yaml' -o -name 'package.xml' \
	-o -name 'setup.cfg' -o -name '*.pt' -o -name 'MODEL_CARD.md' | grep -v /build/ | sort)

.PHONY: venv install demo test benchmark clean

$(VENV)/.requirements: requirements.txt
	test -x $(PY) || $(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip
	$(PY) -m pip install --quiet -r requirements.txt
	touch $@

# A real (non-editable) install, so data_files put the ament index markers under .venv/share. Each
# package's build/ goes first: setuptools copies into it without deleting, so a module removed from
# the source would otherwise be installed again from there.
$(VENV)/.installed: $(VENV)/.requirements $(SOURCES)
	rm -rf $(addsuffix /build,$(PACKAGES))
	$(PY) -m pip install --quiet --no-deps --no-build-isolation --force-reinstall $(addprefix ./,$(PACKAGES))
	touch $@

venv: $(VENV)/.requirements
install: $(VENV)/.installed

# The main job: a short train + evaluate + report through the ROS graph, on defaults.
demo: install
	bash launch_scripts/demo.sh

test: install
	$(VENV)/bin/ruff check .
	$(PY) -m pytest -q

benchmark: install
	$(PY) benchmarks/bench_sim.py

clean:
	rm -rf $(VENV) build *.egg-info */*.egg-info
