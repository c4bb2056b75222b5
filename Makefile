# Two commands on a fresh Debian machine with Python 3.11:
#   make demo   - fake bot in the default maze + ground station; prints the dashboard URL
#   make test   - installs what the tests need (venv, Debian's chromium, TypeScript from npm) and
#                 runs lint, types (Python and the dashboard's JavaScript), tests
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
STAMP := $(VENV)/.installed

.PHONY: demo test lint typecheck jscheck pytest chromium venv bench generate clean lock \
	container-check

KERNELS := $(VENV)/.slam-kernels
KERNEL_SOURCES := $(addprefix server/slam/,jit.py aot.py grid.py rmhc.py tiles.py matcher.py)

LOCK := docker/requirements.lock

venv: $(STAMP) $(KERNELS)

# The runtime dependencies at the versions the image pins (docker/requirements.lock), so the
# tests run on what the image runs; the test and dev tools are not pinned (the wheelhouse's
# stay until `rm -rf $(WHEELS)`). Installed from a wheelhouse outside the work tree that a second
# clone or a fresh venv reuses without the network (pip's own cache keeps nothing here); what it
# lacks (the first run, a new pin) is fetched into it first. No byte-compiling at install:
# Python compiles what it imports.
WHEELS ?= $(HOME)/.cache/botlab/wheels
PIP_LOCAL = $(BIN)/pip install --quiet --no-compile --no-index --find-links $(WHEELS)
PIP_FETCH = $(BIN)/pip wheel --quiet --wheel-dir $(WHEELS)
$(STAMP): pyproject.toml $(LOCK)
	$(PYTHON) -m venv $(VENV)
	$(PYTHON) docker/lock.py --constraints $(VENV)/constraints.txt
	$(PIP_LOCAL) --upgrade pip 2>/dev/null || \
	  { $(PIP_FETCH) pip && $(PIP_LOCAL) --upgrade pip; }
	$(PIP_LOCAL) -c $(VENV)/constraints.txt -e '.[test,dev]' 2>/dev/null || \
	  { $(PIP_FETCH) -c $(VENV)/constraints.txt '.[test,dev]' 'setuptools>=68' && \
	    rm -f $(WHEELS)/botlab-*.whl && \
	    $(PIP_LOCAL) -c $(VENV)/constraints.txt -e '.[test,dev]'; }
	touch $(STAMP)

# The image's pins, compiled again (pip-tools) only when pyproject.toml's dependencies changed.
$(LOCK): pyproject.toml
	$(PYTHON) docker/lock.py

# ... or anew, to the newest versions that fit.
lock:
	$(PYTHON) docker/lock.py --upgrade

# SLAM kernels ahead of time, again whenever a kernel changes (else numba's cache filled)
$(KERNELS): $(STAMP) $(KERNEL_SOURCES)
	$(BIN)/python -m server.slam.aot
	touch $(KERNELS)

demo: venv
	$(BIN)/botlab demo

chromium:
	@command -v chromium >/dev/null 2>&1 || { \
	  echo "installing Debian's chromium for the browser tests"; \
	  SUDO=$$( [ "$$(id -u)" = 0 ] || echo sudo ); \
	  $$SUDO apt-get update -qq && DEBIAN_FRONTEND=noninteractive $$SUDO apt-get install -y -qq chromium >/dev/null; }

lint: venv
	$(BIN)/ruff check .
	$(BIN)/ruff format --check .

# mypy's cache outside the work tree, so a fresh clone checks only what changed (mypy checks
# each cached module against its source's hash, whichever clone wrote it).
MYPY_CACHE ?= $(HOME)/.cache/botlab/mypy
typecheck: venv
	$(BIN)/mypy --cache-dir $(MYPY_CACHE)

# The dashboard's JavaScript, type-checked against the generated web/js/protocol.js (the
# websocket) and web/js/rest.js (the REST API).
node_modules/.installed: package.json package-lock.json
	npm ci --prefer-offline --no-audit --no-fund --loglevel=error
	touch $@

jscheck: node_modules/.installed
	npx --no-install tsc -p jsconfig.json

# Two workers (pytest-xdist, each module whole on one; PYTEST_WORKERS=0 runs serially). What a
# second worker changes is the load: the crossings run in lockstep (server/lockstep.py), and the
# tests on the real-time path wait for what must happen (a message, a dialog) with timeouts only
# a failure reaches, a fixed window only for what must not; each module's processes have their
# own LCM URL, ports and log folder. Checked beside two CPU hogs (README, Development).
PYTEST_WORKERS ?= 2
pytest: venv chromium
	$(BIN)/pytest -n $(PYTEST_WORKERS) --dist loadfile

test: lint typecheck jscheck pytest

bench: venv
	$(BIN)/pytest -m long
	for b in bench/*.py; do echo "== $$b"; $(BIN)/python $$b || exit 1; done

# Builds the image with docker or podman (installed with apt if neither works), runs
# docker/compose.yaml and drives the fake bot to a goal through it; removes what it started.
# Minutes: not part of `make test`. BASE=IMAGE builds on another base (docker/check.py).
container-check: $(LOCK)
	$(PYTHON) docker/check.py

# Everything generated: from lcmtypes/defs/*.lcm, the websocket protocol and the REST API's
# OpenAPI document (tests fail while any of it is stale).
generate: venv
	rm -f lcmtypes/*_t.py lcmtypes/__init__.py
	$(BIN)/lcm-gen -p --ppath . lcmtypes/defs/*.lcm
	$(BIN)/python -m botlab.gen_codes
	$(BIN)/python -m server.wire.gen_protocol
	$(BIN)/python -m server.gen_client

clean:
	rm -rf $(VENV) .mypy_cache .ruff_cache .pytest_cache artifacts node_modules server/slam/_kernels_aot*
