# Each target bootstraps .venv itself on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: test reproduce figures bench lint update-baselines clean mutation

# uv installs the same versions as pip, in a quarter of the time on a fresh clone (12 s against
# 48 s, pip's own cache warm); pip does it where uv cannot be had. Both compile the installed
# packages' bytecode (uv only when asked): a process that imports the simulation otherwise
# compiles numpy's, scipy's, pandas' and matplotlib's sources afresh, about 2 s of CPU each
# time where PYTHONDONTWRITEBYTECODE is set (as on this project's host), and a test run starts
# hundreds of processes.
$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	( $(BIN)/python -m pip install --quiet --disable-pip-version-check uv \
	  && $(BIN)/uv pip install --quiet --compile-bytecode --python $(BIN)/python -e '.[dev]' ) \
	|| $(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[dev]'
	touch $(STAMP)

# Two passes (pyproject.toml, [tool.pytest]): the suite but its timing tests on TEST_WORKERS
# parallel workers (auto: one per CPU), then the timing tests alone: the real-time loop's
# serially on one worker (xdist group "realtime"), the others (containment budgets,
# interrupts, resume kills: mostly waiting on timeouts) beside them on the other; every one
# holds with 8 busy processes beside it (issue 33 item 6), far more than one test.
TEST_WORKERS ?= auto
# The package's own bytecode, compiled where PYTHONDONTWRITEBYTECODE keeps Python from writing
# it (about 0.15 s of CPU saved in every process that imports the simulation; nothing to do
# when it is up to date; a source edited later is compiled afresh, as always).
BYTECODE := PYTHONDONTWRITEBYTECODE= $(BIN)/python -m compileall -q repro
test: $(STAMP)
	$(BYTECODE)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist worksteal -m "not timing"
	$(BIN)/python -m pytest -q -n $(TEST_WORKERS) --dist loadgroup -m timing

reproduce: $(STAMP)
	$(BYTECODE)
	$(BIN)/repro reproduce

figures: $(STAMP)
	$(BIN)/repro fig6
	for n in 7 8 9 10; do $(BIN)/repro fig$$n || exit 1; done

bench: $(STAMP)
	$(BIN)/repro bench

# Regenerate the figure gates' committed references (data/reference/, figures/baseline/) on
# purpose, after a change that is meant to change the figures; commit the result.
update-baselines: $(STAMP)
	$(BIN)/python -m repro.figure_gates update

# Mutation testing of the modules that decide results (see [tool.mutmut] in pyproject.toml);
# slow, not in CI. MUTANTS='repro.analysis.metrics*' restricts the run; results are kept in
# mutants/ (rerunning retests only what changed; rm -rf mutants to start over).
MUTANTS ?=
$(VENV)/.mutmut: $(STAMP)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[dev,mutation]'
	touch $@

mutation: $(VENV)/.mutmut
	-$(BIN)/mutmut run $(MUTANTS)
	$(BIN)/mutmut results --all true | $(BIN)/python tools/mutation_score.py -v

lint: $(STAMP)
	$(BIN)/ruff check .

# Stale hidden .tmp files of killed writers go too (repro/fileio.py decides which are stale: a
# dead writer's or an hour-old one; a concurrent writer's live file stays).
clean:
	$(PYTHON) -m repro.fileio data figures data/reference figures/baseline .
	rm -rf data/signs data/*.parquet data/*.csv data/*.txt data/*.json data/*.key figures/*.png figures/*.pdf \
	       figures/*.svg REPORT.md mutants
