# musclepipe: `make reproduce` sets up and runs the main job; `make test` runs the tests.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup test reproduce compare bench clean

$(BIN)/musclepipe: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	touch $@

setup: $(BIN)/musclepipe

test: setup
	$(BIN)/python -m pytest -q

reproduce: setup
	$(BIN)/musclepipe tables --out reports/tables.md
	$(BIN)/musclepipe tables --claims --out reports/claims.md --csv reports/claims.csv
	$(BIN)/musclepipe figures --out reports/figures
	$(BIN)/python -m musclepipe.quickrelease reports
	$(BIN)/musclepipe sweep configs/thesis.toml --data data --rrd reports/thesis.rrd
	$(BIN)/musclepipe report --out reports

# The thesis sweep -> points -> judged tables (exits 1 while a cell fails; see the README).
compare: setup
	$(BIN)/musclepipe sweep configs/thesis.toml --data data
	$(BIN)/musclepipe analyze --data data
	$(BIN)/musclepipe compare --data data --out reports/comparison.csv

bench: setup
	$(BIN)/python benchmarks/bench_kernel.py

clean:
	rm -rf $(VENV) reports/tables.md reports/claims.md reports/figures reports/quick_release* reports/thesis.rrd reports/REPORT.*
