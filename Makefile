# Two commands on a fresh machine with Python 3.11 and make:
#   make bench   the main job: the benchmark, headless, results under results/
#   make test    the test suite
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: bench quick test lint clean

$(STAMP): pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/python -m pip install --quiet --upgrade pip
	$(BIN)/python -m pip install --quiet -e '.[dev,ray]'
	touch $(STAMP)

bench: $(STAMP)
	$(BIN)/ilc-mj bench

quick: $(STAMP)
	$(BIN)/ilc-mj bench --quick

test: $(STAMP)
	$(BIN)/python -m pytest -q -n auto --dist loadgroup

lint: $(STAMP)
	$(BIN)/ruff check ilc_mj tests benchmarks
	$(BIN)/ruff format --check ilc_mj tests benchmarks
	$(BIN)/lint-imports

clean:
	rm -rf $(VENV) build *.egg-info
