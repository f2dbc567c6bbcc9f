# The two set-up commands of the README: `make run` and `make test`. Each creates .venv if missing.
VENV ?= .venv
PY := $(VENV)/bin/python
PYTHON ?= python3

$(VENV)/bin/python:
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install -q --upgrade pip

# components/ and idl_types/ install as rtcpy_components and rtcpy_idl (pyproject.toml): the strict editable
# mode links every file of the three packages one by one, so a file added or removed anywhere in them means
# installing again (the folders' times say when).
EDITABLE := --config-settings editable_mode=strict
LINKED := $(shell find rtcpy components idl_types -type d -not -name __pycache__)

# Every module compiled once here, before the stamp (a __pycache__ folder made later would date the folders
# after it): with PYTHONDONTWRITEBYTECODE set, as on the CI machines, each process would otherwise compile the
# framework's ~80 modules from source (0.13-0.2 s of CPU per `rtcpy run`; the tests start hundreds of them).
# checked-hash: a module edited later (even within the second, at the same size) is compiled afresh, never run
# stale; a file that does not compile fails here with its SyntaxError shown.
COMPILE := $(PY) -m compileall -q -j 0 --invalidation-mode checked-hash rtcpy components idl_types build tests bench
# The same for pytest's rewritten test modules (its own .pyc, which PYTHONDONTWRITEBYTECODE stops it writing):
# each test process collected in 4.2 s of CPU without them, 1.5 s with them (four processes per `make test`).
# Only a warm-up: a test module that does not collect is reported by the test run itself.
TESTCACHE := PYTHONDONTWRITEBYTECODE= $(PY) -m pytest --collect-only -q -p no:xdist -p no:cacheprovider >/dev/null || true

$(VENV)/.installed-run: pyproject.toml $(LINKED) | $(VENV)/bin/python
	$(PY) -m pip install -q -e . $(EDITABLE)
	$(COMPILE)
	touch $@

$(VENV)/.installed-test: pyproject.toml $(LINKED) | $(VENV)/bin/python
	$(PY) -m pip install -q -e '.[test,corba,record]' $(EDITABLE)
	$(COMPILE)
	$(TESTCACHE)
	touch $@ $(VENV)/.installed-run

.PHONY: run test lint lint-installed bench
run: $(VENV)/.installed-run
	$(VENV)/bin/rtcpy run systems/avoid.yaml $(ARGS)

lint: $(VENV)/.installed-test
	@$(MAKE) --no-print-directory lint-installed

# the lint on the installed venv, without looking at the install stamp again (`test` runs it beside pytest,
# whose imports may write __pycache__ into the linked directories: no reinstall in the middle of the tests)
lint-installed:
	$(VENV)/bin/ruff check .
	$(VENV)/bin/mypy -p rtcpy -p rtcpy_idl -p rtcpy_components

# Four test processes on this two-core machine, fed one test at a time, longest first; the tests of a module
# fixture stay together (tests/conftest.py marks their group). The real-time tests (CORBA peers, ptys, runs to
# the goal on the real clock) spend most of their time waiting: the third and fourth processes fill that idle
# core time (measured in alternation, same tree: -n 4 111.2 / 117.9 s against -n 3 128.2 / 127.8 s; -n 5
# 112.6 / 113.0 s against -n 4 116.1 / 114.8 s, too close to pay for more processes beside the real-time tests).
# The durations of the run order the next one (.pytest_cache).
# The lint runs beside the tests (mypy's cold run is ~7 s of one core, which the tests' real-time waits leave
# idle); its output comes after theirs, and `make test` fails if either fails (the tests' exit status first).
TEST_PROCESSES ?= 4
PYTEST := $(PY) -m pytest -q -n $(TEST_PROCESSES) --dist loadgroup --no-loadscope-reorder
test: $(VENV)/.installed-test
	@log=$$(mktemp); trap 'rm -f "$$log"' EXIT; \
	$(MAKE) --no-print-directory lint-installed >"$$log" 2>&1 & lint=$$!; \
	$(PYTEST); tests=$$?; \
	wait $$lint; linted=$$?; cat "$$log"; \
	[ $$linted -eq 0 ] || echo "make test: the lint failed (above)"; \
	[ $$tests -eq 0 ] && [ $$linted -eq 0 ]

bench: $(VENV)/.installed-test
	$(PY) -m bench
