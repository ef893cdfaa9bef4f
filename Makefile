# flexlv: `make run` sets up and runs the main job, `make test` sets up and runs the tests.
PYTHON ?= python3
VENV := .venv
BIN := $(VENV)/bin
# the runtime install (make run) and the test extras on top of it (make test)
STAMP := $(VENV)/.installed-runtime
TEST_STAMP := $(VENV)/.installed-test

.PHONY: run test lint docs bench clean

$(BIN)/python:
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip

# the setup reports its own time: the install, then numba's cache filled for the flight
# core on both cores (flexlv.flight.precompile; docs/decisions.md #89), so that the first
# command pays no compile
$(STAMP): pyproject.toml | $(BIN)/python
	@start=$$(date +%s); $(BIN)/python -m pip install --quiet -e . && \
	  echo "setup: flexlv installed in $$(( $$(date +%s) - start )) s"
	$(BIN)/python -m flexlv.flight.precompile
	touch $(STAMP)

# pyNastran (the `fe` extra) without its numpy<2 pin, so that the tests run on the
# runtime's numpy (docs/decisions.md, NASTRAN modes)
$(TEST_STAMP): $(STAMP)
	$(BIN)/python -m pip install --quiet -e ".[test]"
	$(BIN)/python -m pip install --quiet --no-deps "pyNastran>=1.4.1"
	touch $(TEST_STAMP)

run: $(STAMP)
	$(BIN)/flexlv reproduce --overwrite --out results

# CI=1: the property tests run derandomised (tests/conftest.py), whoever runs the target.
# Two pytest workers, one test file each at a time (module fixtures stay in one process):
# Files as tests/conftest.py orders them (longest first); on a fresh clone, 2 cores,
# 2026-12-24, 1,240 tests: 8 min 43 s to 11 min 34 s on two clones of the same code
# (.ci/run with the install: 10 min 11 s to 13 min 12 s): near the 15-min budget, trim first.
test: $(TEST_STAMP)
	CI=1 $(BIN)/python -m pytest -q -n 2 --dist loadfile --no-loadscope-reorder

lint: $(TEST_STAMP)
	$(BIN)/ruff check src tests benchmarks

# the documentation site (mkdocs-material, API reference from the docstrings) into site/,
# warnings as errors
docs: $(STAMP)
	$(BIN)/python -m pip install --quiet -e ".[docs]"
	NO_MKDOCS_2_WARNING=1 $(BIN)/python -m mkdocs build --strict

bench: $(STAMP)
	$(BIN)/python -m pip install --quiet -e ".[bench]"
	$(BIN)/python benchmarks/bench_simulate.py
	$(BIN)/python benchmarks/bench_montecarlo.py

clean:
	rm -rf $(VENV) results build site *.egg-info
	# numba's cache files: a cached function is recompiled only when its own file changes,
	# not when a function it inlines from another file does (docs/decisions.md #66)
	find src -name '*.nbi' -delete -o -name '*.nbc' -delete
