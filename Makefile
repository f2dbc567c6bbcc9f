# The two set-up commands of the README: `make run` and `make test`. Each creates .venv if missing.
VENV ?= .venv
PY := $(VENV)/bin/python
PYTHON ?= python3

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

$(VENV)/.installed-run: pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install -q -e .
	touch $@

$(VENV)/.installed-test: pyproject.toml | $(VENV)/bin/python
	$(PY) -m pip install -q -e '.[test,corba,record]'
	touch $@ $(VENV)/.installed-run

.PHONY: run test lint bench
run: $(VENV)/.installed-run
	$(VENV)/bin/rtcpy run systems/avoid.yaml $(ARGS)

lint: $(VENV)/.installed-test
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy rtcpy idl_types components

test: lint
	$(PY) -m pytest -q

bench: $(VENV)/.installed-test
	$(PY) -m bench
