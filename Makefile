# formnav — quick start: `make demo` and `make test`.
PYTHON ?= python3
VENV   := .venv
PY     := $(VENV)/bin/python
STAMP  := $(VENV)/.installed

.PHONY: demo test test-fast lint bench bench-numpy docs gallery clean help

help:
	@echo "make demo   set up .venv and run the paper scenario into out/paper/ (figures, animation, metrics)"
	@echo "make test   set up .venv, lint (ruff), type-check (mypy) and run the test suite"
	@echo "make test-fast  the same without the slow tests (smoke runs, numpy-engine runs)"
	@echo "make bench  the speed table, scaling plot, the metrics' share and the IR-SIM/navground comparison"
	@echo "make bench-numpy  per-step costs of the numpy engine and per-scan LIDAR costs"
	@echo "make docs   build the documentation site offline into docs/_build/html (warnings are errors)"
	@echo "make gallery  run every packaged scenario into docs/gallery/ (figures, replays) and docs/gallery.md"

$(PY):
	$(PYTHON) -m venv $(VENV)
	$(PY) -m pip install --quiet --upgrade pip

$(STAMP): $(PY) pyproject.toml
	$(PY) -m pip install --quiet -e '.[dev]'
	@touch $(STAMP)

demo: $(STAMP)
	$(VENV)/bin/formnav run paper -o out/paper --animate --replay

lint: $(STAMP)
	$(VENV)/bin/ruff check src tests benchmarks
	$(VENV)/bin/ruff format --check src tests benchmarks
	$(VENV)/bin/mypy src

# the tests write bytecode even where the environment turns it off (PYTHONDONTWRITEBYTECODE):
# otherwise every test worker and every subprocess compiles formnav's sources again
# (importing the CLI: 1.7 s without .pyc files, 1.05 s with them)
TEST_ENV := MPLBACKEND=Agg PYTHONDONTWRITEBYTECODE=

# the engines compile (once per source version, into the on-disk cache) while lint runs:
# the compiled loop on one core; lint and then the numpy engine's stages on the other (most
# of those stages the loop has compiled and cached by then, so they load); one build of the
# documentation site beside them (niced, one process), which the docs tests check
# (tests/sitebuild.py) instead of building their own. The test workers then load the
# engines instead of each compiling them again.
test: $(STAMP)
	@site=$$(mktemp -d); \
	  nice $(PY) tests/sitebuild.py "$$site" --jobs 1 & docs=$$!; \
	  $(VENV)/bin/formnav warmup --engine numba -q & loop=$$!; \
	  { $(MAKE) --no-print-directory lint && $(VENV)/bin/formnav warmup --engine numpy -q; } \
	    || { kill $$loop $$docs; rm -rf "$$site"; exit 1; }; \
	  wait $$loop || { kill $$docs; rm -rf "$$site"; exit 1; }; \
	  FORMNAV_TEST_SITE="$$site" $(TEST_ENV) $(PY) -m pytest -q -n 2 --dist worksteal; \
	  tests=$$?; wait $$docs; rm -rf "$$site"; exit $$tests

# the compiled engine first (a few seconds when the cache holds it; otherwise one
# compilation instead of one per test worker), then lint alongside the tests (mypy takes
# one core for about 25 s with an empty cache)
test-fast: $(STAMP)
	@$(VENV)/bin/formnav warmup --engine numba -q & loop=$$!; \
	  $(VENV)/bin/formnav warmup --engine numpy -q & stages=$$!; \
	  wait $$loop; compiled=$$?; wait $$stages && [ $$compiled = 0 ]
	@$(MAKE) --no-print-directory lint & lint=$$!; \
	  $(TEST_ENV) $(PY) -m pytest -q -n 2 --dist worksteal -m 'not slow'; tests=$$?; \
	  wait $$lint && exit $$tests

bench: $(STAMP)
	$(PY) benchmarks/bench_engine.py
	$(PY) benchmarks/bench_metrics.py
	$(PY) benchmarks/bench_sweep.py
	$(PY) benchmarks/bench_envs.py
	bash benchmarks/peers/setup.sh
	$(PY) benchmarks/peers/run.py

bench-numpy: $(STAMP)
	$(PY) benchmarks/bench_step.py
	$(PY) benchmarks/bench_lidar.py
	$(PY) benchmarks/bench_fast_lidar.py

docs: $(STAMP)
	$(VENV)/bin/sphinx-build -W --keep-going -n -j auto -b html docs docs/_build/html

gallery: $(STAMP)
	MPLBACKEND=Agg $(PY) examples/gallery.py

clean:
	rm -rf out .pytest_cache .mypy_cache .ruff_cache
