# kneesea — every target creates or reuses the local virtual environment .venv
# (pip byte-compiles what it installs one file after another, 45 s of a fresh set-up; compileall
# does the same on every core, 18 s; 13 s without what no process of kneesea imports: the
# libraries' own test suites (a third of their source), the installer and mypy (compiled by
# mypyc), fontTools (fonts for PDF, the figures are PNG) and pygments. Not compiling at all is
# no option: the first `kneesea run` would compile its imports after the drive is connected
# and miss the node's heartbeat. The venv's own pip installs the editable project, PEP 660, so
# it is not upgraded first.)
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed
OUT    ?= out
NOT_COMPILED := /tests?/|/site-packages/(pip|setuptools|pkg_resources|mypy|mypyc|fontTools|pygments)/

.PHONY: reproduce test lint bench bench-full bench-update soak clean venv

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --no-compile -e '.[dev]'
	$(BIN)/python -m compileall -q -j 0 -x '$(NOT_COMPILED)' $(VENV)/lib
	touch $(STAMP)

venv: $(STAMP)

reproduce: $(STAMP)
	$(BIN)/kneesea reproduce --out $(OUT)

lint: $(STAMP)
	$(BIN)/ruff check src tests bench
	$(BIN)/ruff format --check src tests bench
	$(BIN)/mypy

# Every process of the suite (two pytest workers, the worker pools, Dask workers and the
# child processes some tests start: a few dozen) imports kneesea: its bytecode is compiled once
# here, and written where an environment that sets PYTHONDONTWRITEBYTECODE would not let pytest
# keep its rewritten test modules (a collection costs about half as much the second time).
# The simulator's numba kernels (20 s of one core when the cache is cold, as in a fresh clone)
# are compiled beside the lint (mypy: one core), not in pytest's controller before its workers
# start; either failing fails the target.
test: $(STAMP)
	$(BIN)/python -m compileall -q -j 0 src
	$(BIN)/python -c "from kneesea.sim.warm import compile_kernels; compile_kernels()" & \
	  warm=$$!; $(MAKE) --no-print-directory lint; lint=$$?; wait $$warm; kernels=$$?; \
	  test $$lint -eq 0 && test $$kernels -eq 0
	PYTHONDONTWRITEBYTECODE= $(BIN)/python -m pytest -n 2 $(if $(FAST),-m "not slow",)

# A few minutes; writes the untracked bench/results.local.json. The 147-design spring sweep
# (5 minutes more) runs in bench-full; bench-update rewrites the tracked bench/results.json.
bench: $(STAMP)
	$(BIN)/python bench/run.py --out bench/results.local.json

bench-full: $(STAMP)
	$(BIN)/python bench/run.py --full --out bench/results.local.json

bench-update: $(STAMP)
	$(BIN)/python bench/run.py --full --out bench/results.json

# Issue 11's soak: ten 60 s variable-impedance sessions at 200 Hz over the simulated EPOS,
# then ten more with one CPU burner (about 25 minutes; run it on a quiet machine). Writes the
# counts to bench/results.local.json; SOAK="--runs 3 --duration 20" for a short one.
soak: $(STAMP)
	$(BIN)/python bench/soak.py $(SOAK)
	$(BIN)/python bench/soak.py --burner $(SOAK)

clean:
	rm -rf $(VENV) $(OUT) .pytest_cache .mypy_cache .ruff_cache
