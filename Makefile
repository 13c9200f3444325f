# reefscout: `make demo` runs the main job, `make test` the tests; both set everything up first.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed-stamp
DEMO   ?= demo-output

.PHONY: all install demo test test-all bench lint docs clean

all: test

# torch: the CPU wheel on this machine's disk (a plain `torch` requirement pulls a multi-GB
# CUDA build), installed before the project so nothing else can pull another build.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install -q --upgrade pip
	$(BIN)/python -m pip install -q torch==2.13.0
	$(BIN)/python -m pip install -q -e '.[dev,raw]'
	@command -v chromium >/dev/null || apt-get install -y -q chromium 2>/dev/null || \
		echo "note: Chromium missing (apt-get install chromium); the browser test will skip"
	touch $(STAMP)

install: $(STAMP)

demo: $(STAMP)
	$(BIN)/reefscout info
	$(BIN)/reefscout demo --out $(DEMO)
	@echo "demo report: $(DEMO)/report.md (mission.png, queries.png, log.json)"

# three workers (pytest-xdist) on two cores, tests handed out one at a time and stolen when a
# worker runs dry: many tests wait on servers and browsers, every thread pool the code uses
# is pinned to one thread per worker, and a file's tests no longer queue behind each other
# (measured here: -n 2 loadfile 5 min 26 s, -n 3 loadfile 4 min 52 s, -n 3 worksteal 4 min 42 s)
PYTEST_PAR ?= -n 3 --dist worksteal
# the 20-client load test polls for REEFSCOUT_LOAD_S seconds: 8 here, 20 in test-all;
# REEFSCOUT_WORKERS=1: experiments run their chunks in the test's own process (the three
# pytest workers already fill both cores; test-all keeps the process pools)
# PYTHONDONTWRITEBYTECODE= (empty: off), where the environment sets it: each pytest worker,
# server and CLI process would otherwise compile every reefscout module and re-run pytest's
# assertion rewriting of every plugin module (~7 s of CPU per worker) from source
test: $(STAMP)
	PYTHONDONTWRITEBYTECODE= NUMBA_NUM_THREADS=1 REEFSCOUT_LOAD_S=8 REEFSCOUT_WORKERS=1 \
		$(BIN)/python -m pytest -q $(PYTEST_PAR)

test-all: $(STAMP)
	PYTHONDONTWRITEBYTECODE= NUMBA_NUM_THREADS=1 HYPOTHESIS_PROFILE=explore \
		$(BIN)/python -m pytest -q $(PYTEST_PAR) -m "slow or not slow"

bench: $(STAMP)
	$(BIN)/python -m pip install -q rostpy  # the peer of benchmarks/bench_rostpy.py
	$(BIN)/python -m pip install -q smpybandits bayesianbandits  # benchmarks/bench_peers_olp.py
	$(BIN)/python benchmarks/run.py

# the documentation site (MkDocs + mkdocstrings) into site/; --strict: a broken link, a missing
# page or a docstring mkdocstrings cannot read fails the build
docs: $(STAMP)
	NO_MKDOCS_2_WARNING=1 $(BIN)/mkdocs build --strict --quiet
	@echo "documentation: site/index.html"

lint: $(STAMP)
	$(BIN)/ruff check src tests benchmarks

clean:
	rm -rf $(DEMO) bench-results site .pytest_cache .ruff_cache .hypothesis
