# Two entry points do all set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

# Robot models: an offline Menagerie copy in SHARED_MENAGERIE is used when present and
# MENAGERIE_ROOT is unset; with neither, `robots` fetches them into the package's cache once.
SHARED_MENAGERIE ?= ../shared/menagerie
ifeq ($(origin MENAGERIE_ROOT), undefined)
  ifneq ($(wildcard $(SHARED_MENAGERIE)),)
    export MENAGERIE_ROOT := $(abspath $(SHARED_MENAGERIE))
  endif
endif
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: run test lint robots lock clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

# Every package comes from a lock of exact versions and hashes; the package itself goes on top with
# no dependencies of its own, so nothing is resolved anew. The dev lock holds the run lock's pins.
$(VENV)/.installed: requirements/run.lock pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q --require-hashes -r requirements/run.lock
	$(BIN)/pip install -q --no-deps -e .
	touch $@

$(VENV)/.installed-dev: requirements/dev.lock pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q --require-hashes -r requirements/dev.lock
	$(BIN)/pip install -q --no-deps -e .
	touch $@ $(VENV)/.installed

# The locks are resolved from pyproject.toml for every platform and Python >= 3.11, with the
# hash of every file of each pinned version; a pin that still fits is kept, so `make lock` after
# editing the dependencies moves only what it must. LOCK_ARGS=--upgrade (or --upgrade-package
# NAME) moves pins on. The run lock is constrained by the dev lock: the two never disagree.
LOCK_TOOL := .venv-lock
UV_VERSION := 0.13.8
LOCK_ARGS ?=
COMPILE = $(LOCK_TOOL)/bin/uv pip compile -q pyproject.toml --universal --python-version 3.11 \
	--generate-hashes --custom-compile-command "make lock" $(LOCK_ARGS)

$(LOCK_TOOL)/bin/uv:
	$(PYTHON) -m venv $(LOCK_TOOL)
	$(LOCK_TOOL)/bin/pip install -q uv==$(UV_VERSION)

lock: | $(LOCK_TOOL)/bin/uv
	mkdir -p requirements
	$(COMPILE) --extra dev -o requirements/dev.lock
	$(COMPILE) -c requirements/dev.lock -o requirements/run.lock

# No prerequisite of its own, so that `run` and `test` install first (left to right) and a
# test can call it with another BIN.
robots:
	$(BIN)/wastesort fetch-robots

run: $(VENV)/.installed robots
	$(BIN)/wastesort run --station conveyor --seed 0 --out out/run

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check src tests

test: $(VENV)/.installed-dev robots
	$(BIN)/ruff check src tests
	$(BIN)/pytest -n 2

clean:
	rm -rf $(VENV) $(LOCK_TOOL) out
