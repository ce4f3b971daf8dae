# Each target bootstraps .venv itself on a fresh machine.
PYTHON ?= python3
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: test reproduce bench lint clean

$(STAMP): pyproject.toml
	test -x $(BIN)/python || $(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --disable-pip-version-check -e '.[dev]'
	touch $(STAMP)

test: $(STAMP)
	$(BIN)/ruff check .
	$(BIN)/python -m pytest -q

reproduce: $(STAMP)
	$(BIN)/repro reproduce

bench: $(STAMP)
	$(BIN)/repro bench

lint: $(STAMP)
	$(BIN)/ruff check .

clean:
	rm -rf data/*.parquet figures/*.png figures/*.pdf figures/*.svg
