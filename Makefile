# Two commands do everything on a fresh machine with Python 3.10-3.13:
#   make demo   set up (venv, locked install, colcon build), then run the experiment
#   make test   set up, then run the whole test suite
# Both are idempotent: each step re-runs only when its inputs changed.
# Other targets: test-fast (the tests that start no ROS node), bench, docs (the manual, into
# site/), lock, clean.

SHELL := /bin/bash
PYTHON ?= python3
VENV := .venv
VPY := $(VENV)/bin/python
WS := ros2_ws
PACKAGES := gantry_interfaces gantry_common gantry_sim gist_controller ilc_core ilc_manager \
  gantry_experiments
TOOLS := gantry-experiment gantry-bag gantry-report gantry-compare gantry-sweep gantry-tune \
  gantry-params gantry-identify
TRIALS ?= 8
DEMO_OUT ?= results/demo-$(shell date +%Y%m%d-%H%M%S)
PYTEST_ARGS ?=

SOURCES := $(shell find $(WS)/src -type f -not -path '*/__pycache__/*' -not -name '*.pyc')
# What a colcon build bakes in (CMake caches, generated code, the .pth and links into the
# venv): the checkout's and the venv's absolute paths and the Python version.
BUILD_ENV := $(WS)/build-env.txt

.PHONY: demo test test-fast setup build clean lock bench docs FORCE

demo: build
	@out=$(DEMO_OUT); mkdir -p "$$(dirname "$$out")"; \
	$(VENV)/bin/gantry-experiment --backend graph --trials $(TRIALS) --out $$out && \
	$(VENV)/bin/gantry-report $$out

test: build
	$(VPY) -m pytest $(PYTEST_ARGS)

# The unit tier: every test but those marked graph (they start ROS 2 nodes; tests/conftest.py
# marks each test that takes a ROS domain) and the stall matrix (already out of make test).
test-fast: build
	$(VPY) -m pytest -m 'not graph and not stall_matrix' $(PYTEST_ARGS)

setup: $(VENV)/.installed

build: $(VENV)/.built

bench: build
	$(VPY) bench/speed.py

# The manual: docs/ built by MkDocs (mkdocs-material) into site/, with no warning allowed. The
# parameter reference page is generated from the parameter specs by gantry-params.
PARAMS_PAGE := docs/reference/parameters.md
docs: build
	@$(VPY) -c 'import mkdocs, material' 2>/dev/null || { \
	  lock=requirements/lock-py$$($(VPY) -c 'import sys; print("%d%d" % sys.version_info[:2])').txt; \
	  echo "installing mkdocs and mkdocs-material ($$lock) into $(VENV)"; \
	  $(VPY) -m pip install --quiet --disable-pip-version-check -c $$lock mkdocs mkdocs-material \
	    || { echo "error: installing mkdocs failed; check the access to the package index." >&2; \
	         exit 1; }; }
	@test -x $(VENV)/bin/gantry-params || { \
	  echo "error: $(VENV)/bin/gantry-params was not found, so $(PARAMS_PAGE) (the parameter" \
	       "reference) cannot be generated. It is installed by 'make build' with the" \
	       "gantry_experiments package that provides it." >&2; exit 1; }
	@mkdir -p $(dir $(PARAMS_PAGE))
	@$(VENV)/bin/gantry-params --format markdown > $(PARAMS_PAGE).new || { rm -f $(PARAMS_PAGE).new; \
	  echo "error: 'gantry-params --format markdown' failed" >&2; exit 1; }
	@mv $(PARAMS_PAGE).new $(PARAMS_PAGE)
	@# NO_MKDOCS_2_WARNING: mkdocs-material's start-up notice about MkDocs 2.0, which does not
	@# apply to the pinned MkDocs 1.6 (the build's own warnings stay on, and fail it: --strict).
	NO_MKDOCS_2_WARNING=1 $(VENV)/bin/mkdocs build --strict --site-dir site

# The venv, made with a supported interpreter.
$(VENV)/bin/python:
	@ver=$$($(PYTHON) -c 'import sys; print("%d.%d" % sys.version_info[:2])' 2>/dev/null) || { \
	  echo "error: '$(PYTHON)' was not found. Install Python 3.10-3.13, or run" \
	       "'make PYTHON=/path/to/python3.X ...'." >&2; exit 1; }; \
	case $$ver in 3.10|3.11|3.12|3.13) ;; *) \
	  echo "error: $(PYTHON) is Python $$ver; the ROS 2 Jazzy wheels need Python 3.10-3.13." \
	       "Run 'make PYTHON=python3.12 ...' (or another supported version)." >&2; exit 1;; esac; \
	echo "creating $(VENV) with Python $$ver"; \
	$(PYTHON) -m venv $(VENV) || { echo "error: '$(PYTHON) -m venv' failed;" \
	  "install the venv module (Debian: apt-get install python3-venv)." >&2; exit 1; }

# The locked install: requirements.in constrained by the lock of this Python version.
$(VENV)/.installed: $(VENV)/bin/python requirements/requirements.in requirements/lock-py*.txt
	@lock=requirements/lock-py$$($(VPY) -c 'import sys; print("%d%d" % sys.version_info[:2])').txt; \
	test -f $$lock || { echo "error: no lock file $$lock for this Python" >&2; exit 1; }; \
	echo "installing $$lock into $(VENV)"; \
	$(VPY) -m pip install --quiet --disable-pip-version-check \
	  -r requirements/requirements.in -c $$lock > $(VENV)/pip-install.log 2>&1 || { \
	  grep -v 'is ignored: it is neither' $(VENV)/pip-install.log | tail -30; \
	  echo "error: installing $$lock failed (log: $(VENV)/pip-install.log). Check the" \
	       "access to the package index, then re-run make." >&2; exit 1; }; \
	$(VPY) -m pip check --disable-pip-version-check >/dev/null || { \
	  $(VPY) -m pip check; echo "error: the venv is inconsistent; remove $(VENV) and re-run." >&2; \
	  exit 1; }
	@touch $@

# Rewritten only when the checkout or the venv moved or the venv's Python changed; then the
# old build and install are stale as a whole, so they go and the next step builds afresh.
$(BUILD_ENV): $(VENV)/.installed FORCE
	@now="checkout $(CURDIR); venv $$($(VPY) -c 'import platform, sys; \
	  print(sys.prefix + "; python " + platform.python_version())')"; \
	if [ "$$(cat $@ 2>/dev/null)" != "$$now" ]; then \
	  if [ -f $@ ]; then echo "$(WS) was built for: $$(cat $@)"; \
	    echo "now: $$now; removing $(WS)/build and $(WS)/install to build afresh"; fi; \
	  rm -rf $(WS)/build $(WS)/install $(WS)/log; echo "$$now" > $@; fi

# colcon build, then make the install importable from the venv and its tools callable.
# gantry_interfaces (ament_cmake, rosidl) needs CMake and a C/C++ compiler from the system, the
# venv in AMENT_PREFIX_PATH (the typesupports are found through the ament index), the venv
# first in CMAKE_PREFIX_PATH (before a ROS install a shell may have sourced) and the venv's
# Python for the generators; the other pip-wheel workarounds are in its
# cmake/pip_wheel_fixes.cmake.
$(VENV)/.built: $(VENV)/.installed $(BUILD_ENV) $(SOURCES)
	@for tool in cmake cc c++; do command -v $$tool >/dev/null || { \
	  echo "error: '$$tool' was not found; gantry_interfaces needs CMake >= 3.21 and a C/C++" \
	       "compiler (Debian: apt-get install cmake g++)." >&2; exit 1; }; done
	@echo "colcon build ($(PACKAGES))"
	@cd $(WS) && PATH="$(CURDIR)/$(VENV)/bin:$$PATH" AMENT_PREFIX_PATH="$(CURDIR)/$(VENV)" \
	  CMAKE_PREFIX_PATH="$(CURDIR)/$(VENV)" $(CURDIR)/$(VPY) -m colcon \
	  --log-base log build --build-base build --install-base install \
	  --event-handlers console_cohesion- summary- status- terminal_title- \
	  --cmake-args -DPython3_EXECUTABLE=$(CURDIR)/$(VPY) \
	  > $(CURDIR)/$(WS)/colcon-build.log 2>&1 || { \
	  tail -40 $(CURDIR)/$(WS)/colcon-build.log; \
	  echo "error: colcon build failed; the full log is $(WS)/colcon-build.log" >&2; exit 1; }
	@$(VPY) tools/link_install.py $(WS)/install $(VENV) $(PACKAGES) -- $(TOOLS)
	@touch $@

lock:
	tools/lock.sh

clean:
	rm -rf site $(WS)/build $(WS)/install $(WS)/log $(WS)/colcon-build.log $(BUILD_ENV) \
	  $(VENV)/.built
