# Two entry points do all set-up on a fresh machine: `make run` and `make test`.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin

# Offline robot models: use the shared Menagerie copy when present and nothing else is set.
ifeq ($(origin MENAGERIE_ROOT), undefined)
  ifneq ($(wildcard ../shared/menagerie),)
    export MENAGERIE_ROOT := $(abspath ../shared/menagerie)
  endif
endif
export MUJOCO_GL ?= egl
export PYOPENGL_PLATFORM ?= egl

.PHONY: run test lint clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip

$(VENV)/.installed: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e .
	touch $@

$(VENV)/.installed-dev: pyproject.toml | $(BIN)/python
	$(BIN)/pip install -q -e ".[dev]"
	touch $@ $(VENV)/.installed

run: $(VENV)/.installed
	$(BIN)/wastesort run --station conveyor --seed 0 --out out/run

lint: $(VENV)/.installed-dev
	$(BIN)/ruff check src tests

test: $(VENV)/.installed-dev
	$(BIN)/ruff check src tests
	$(BIN)/pytest -n 2

clean:
	rm -rf $(VENV) out
