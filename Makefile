# Two commands on a fresh machine with Python 3.11 and make:
#   make bench   the main job: the benchmark, headless, results under results/
#   make test    the test suite
PYTHON ?= $(shell command -v python3.11 || command -v python3)
VENV   := .venv
BIN    := $(VENV)/bin
STAMP  := $(VENV)/.installed

.PHONY: bench quick test lint clean mutation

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

# Mutation testing, not part of `make test` or CI (minutes to an hour on 2 cores; README
# "Mutation testing"): mutmut over the laws, metrics, results, config and report modules
# ([tool.mutmut] in pyproject.toml), each mutant against the tests of its fast selection
# that reach it; then the kill rate per module from mutmut's results. Incremental: a rerun
# checks only mutants of changed code. MUTATE picks mutants by name pattern, e.g.
#   make mutation MUTATE='ilc_mj.run.metrics.* ilc_mj.control.laws.classic.*'
# `.venv/bin/mutmut results` lists the survivors, `.venv/bin/mutmut show NAME` shows one.
MUTATE ?=
MUTATION_JOBS ?= 2
mutation: $(STAMP)
	$(BIN)/python -m pip install --quiet -e '.[dev,mutation]'
	HYPOTHESIS_PROFILE=dev $(BIN)/mutmut run --max-children $(MUTATION_JOBS) $(MUTATE)
	@$(BIN)/mutmut results --all true | sed -E -n 's/^ *([a-z0-9_.]+)\.x.*: ([a-z ]+)$$/\1|\2/p' | awk -F'|' \
	  '$$2 != "not checked" && $$2 != "skipped" { n[$$1]++; if ($$2 == "killed" || $$2 == "timeout") k[$$1]++ } \
	  END { for (m in n) printf "%-32s %5d mutants %5d killed %6.1f %%\n", m, n[m], k[m], 100 * k[m] / n[m] }' | sort

clean:
	rm -rf $(VENV) build *.egg-info
