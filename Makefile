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

.PHONY: run test lint robots clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e .
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e ".[dev]"
	touch $@ $(VENV)/.installed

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
	rm -rf $(VENV) out
