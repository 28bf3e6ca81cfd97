# musclepipe: `make reproduce` sets up and runs the main job; `make test` runs the tests.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup test wheel-check reproduce sweep-thesis sweep-quick-release sweep-figures claims figures quick-release compare sensitivity identify-design bench clean browser-check

$(BIN)/musclepipe: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	@# bytecode as a normal install has it: pip writes none where PYTHONDONTWRITEBYTECODE is set
	@# (as on these machines), and every fresh process then recompiles pandas and numba (~1.4 s)
	$(BIN)/python -m compileall -q -j 0 $(VENV)/lib > /dev/null || true
	touch $@

setup: $(BIN)/musclepipe

test: setup
	$(BIN)/python -m pytest -q

# A wheel as a user installs it: built from a copy of the package (no build/ in the checkout),
# installed into a fresh venv, run from a folder outside the repo (thesis tables from package
# data, the tables' runs swept there from a copy of configs/; git provenance must read "unknown").  CI runs it after `make test`.
wheel-check: setup
	@set -e; tmp=$$(mktemp -d); trap 'rm -rf "$$tmp"' EXIT; \
	mkdir "$$tmp/src" && tar --exclude=__pycache__ -cf - pyproject.toml musclepipe | tar -xf - -C "$$tmp/src"; \
	$(BIN)/pip wheel -q --no-deps -w "$$tmp/dist" "$$tmp/src"; \
	$(PYTHON) -m venv "$$tmp/venv"; "$$tmp/venv/bin/pip" install -q "$$tmp"/dist/musclepipe-*.whl; \
	cd "$$tmp"; \
	"$$tmp/venv/bin/python" -c "import musclepipe, sys; from musclepipe.pipeline.provenance import git_state; \
	sys.exit(0 if musclepipe.__file__.startswith('$$tmp/venv/') and git_state()['commit'] is None else 'not the wheel')"; \
	cp -r $(CURDIR)/configs "$$tmp/configs"; \
	"$$tmp/venv/bin/musclepipe" sweep configs/thesis.toml models=1,5,9 --data data > /dev/null; \
	"$$tmp/venv/bin/musclepipe" tables --data data > tables.md && grep -q "5.5" tables.md; \
	"$$tmp/venv/bin/musclepipe" run -m 4 -f 100 -l 5 -T 0.5 -o m4.parquet; \
	echo "wheel-check: $$(ls "$$tmp"/dist) installs and runs outside the checkout"

# sweeps -> analyze / claims / figures / quick release / compare -> report: each stage reads the
# files of the one before (the sweeps' Parquet under $(DATA), then the CSVs under reports/), the
# independent parts two at a time (2 cores); `compile` first so that the parallel steps load
# numba's cache instead of compiling twice.
DATA ?= data
MP := $(BIN)/musclepipe

reproduce: setup
	$(MP) compile
	$(MAKE) --no-print-directory -j2 --output-sync=target claims figures quick-release compare sensitivity identify-design
	$(MP) report --data $(DATA) --out reports --comparison reports/comparison.csv --claims reports/claims.csv \
		--quick-release reports

# The sweeps (each a no-op once its runs are in $(DATA)); the thesis sweep writes its rerun recording.
sweep-thesis: setup
	$(MP) sweep configs/thesis.toml --data $(DATA) --rrd reports/thesis.rrd

sweep-quick-release: setup
	$(MP) sweep configs/quick-release.toml --data $(DATA)

sweep-figures: setup
	$(MP) sweep configs/figures.toml --data $(DATA)

claims: sweep-thesis
	$(MP) tables --claims --data $(DATA) --out reports/claims.md --csv reports/claims.csv

figures: sweep-thesis sweep-figures sweep-quick-release
	$(MP) figures --data $(DATA) --out reports/figures

quick-release: sweep-quick-release
	$(BIN)/python -m musclepipe.analysis.quickrelease reports --data $(DATA)

# The thesis sweep -> points -> judged Tables 5.1-5.5 (exits 1 if a cell fails).
compare: sweep-thesis
	$(MP) analyze --data $(DATA)
	$(MP) compare --data $(DATA) --out reports/comparison.csv

# REPORT.html and the web viewer in headless Chromium (chromium and chromium-driver installed with apt-get
# where missing, as on CI): screenshots under reports/screenshots, fails on literal Markdown in the
# rendered text, a web viewer that draws no data, or a port `musclepipe view` leaves served after
# SIGTERM (scripts/browser_check.py).  Run after `make reproduce`.
browser-check: setup
	@command -v chromium > /dev/null && command -v chromedriver > /dev/null || { $$(command -v sudo) apt-get update -q && $$(command -v sudo) apt-get install -y -q chromium chromium-driver; }
	CI=1 $(BIN)/python scripts/browser_check.py --report reports/REPORT.html --out reports/screenshots \
		$$(test -f reports/thesis.rrd && echo --rrd reports/thesis.rrd)

# Sobol indices of the thesis's quantities (configs/sensitivity-thesis.toml; docs/sensitivity.md),
# runs in their own data directory: `analyze` (running beside it) then reads the same rows every time
sensitivity: setup
	$(MP) sensitivity configs/sensitivity-thesis.toml --data $(DATA)/sensitivity --out reports/sensitivity

# The quick-release protocol designed for `identify` (docs/identify.md; ~3 min), read by the report
identify-design: setup
	$(MP) identify-design --out reports/identify-design

bench: setup
	$(BIN)/python benchmarks/bench_kernel.py
	$(BIN)/python benchmarks/bench_cli.py

clean:
	rm -rf $(VENV) reports/tables.md reports/claims.* reports/comparison.csv reports/figures reports/quick_release* reports/thesis.rrd reports/REPORT.* reports/screenshots
