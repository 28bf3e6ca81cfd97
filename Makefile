# musclepipe: `make reproduce` sets up and runs the main job; `make test` runs the tests.
PYTHON ?= python3
VENV ?= .venv
BIN := $(VENV)/bin

.PHONY: setup test test-serial test-fast wheel-check reproduce sweep-thesis sweep-quick-release sweep-figures claims figures quick-release compare sensitivity identify-design bench clean browser-check

$(BIN)/musclepipe: pyproject.toml
	$(PYTHON) -m venv $(VENV)
	$(BIN)/pip install -q --upgrade pip
	$(BIN)/pip install -q -e '.[test]'
	@# bytecode as a normal install has it: pip writes none where PYTHONDONTWRITEBYTECODE is set
	@# (as on these machines), and every fresh process then recompiles pandas and numba (~1.4 s)
	@# and this package's modules (the editable install leaves them as source; docs/performance.md)
	$(BIN)/python -m compileall -q -j 0 $(VENV)/lib musclepipe > /dev/null || true
	touch $@

setup: $(BIN)/musclepipe

# Every tier, on two pytest-xdist workers: what CI runs.  Tests that share an expensive fixture, serve
# ports or time the processes they signal run together on one (xdist_group marks, tests/conftest.py).
# --durations=15: pyproject.toml.
test: setup
	$(BIN)/python -m pytest -q -n 2 --dist loadgroup

# Every tier in one process, in file order (a failure's neighbours as they ran; pdb works).
test-serial: setup
	$(BIN)/python -m pytest -q

# The inner loop: every test but those marked slow (compiles, sweeps, signalled processes).
test-fast: setup
	$(BIN)/python -m pytest -q -m "not slow"

# A wheel as a user installs it: built from a copy of the package (no build/ in the checkout),
# installed into a fresh venv, run from an empty folder with no configs/ (the shipped configs by
# name; git provenance must read "unknown"): usage, -h, configs, a sweep and the thesis's tables,
# compare on an empty dataset (<= 3 lines, non-zero, nothing written), a run; then the whole
# pipeline from there (`musclepipe reproduce`: REPORT.html and >= 40 figures), which QUICK=1
# leaves out.  CI runs it after `make test`.
wheel-check: setup
	@set -e; tmp=$$(mktemp -d); trap 'rm -rf "$$tmp"' EXIT; \
	mkdir "$$tmp/src" && tar -h --exclude=__pycache__ -cf - pyproject.toml README.md LICENSE musclepipe | tar -xf - -C "$$tmp/src"; \
	$(BIN)/pip wheel -q --no-deps -w "$$tmp/dist" "$$tmp/src"; \
	$(PYTHON) -m venv "$$tmp/venv"; "$$tmp/venv/bin/pip" install -q "$$tmp"/dist/musclepipe-*.whl; \
	mkdir "$$tmp/empty"; cd "$$tmp/empty"; mp="$$tmp/venv/bin/musclepipe"; \
	"$$tmp/venv/bin/python" -c "import musclepipe, sys; from musclepipe.pipeline.provenance import git_state; \
	sys.exit(0 if musclepipe.__file__.startswith('$$tmp/venv/') and git_state()['commit'] is None else 'not the wheel')"; \
	"$$mp" > usage.txt && grep -q "^Usage: musclepipe" usage.txt; \
	"$$mp" -h | grep -q "reproduce"; \
	"$$mp" configs | grep -q "^thesis "; "$$mp" configs copy example cfg > /dev/null && test -f cfg/example.toml; \
	"$$mp" sweep thesis models=1,5,9 --data d > /dev/null; \
	"$$mp" tables --data d > tables.md && grep -q "13.78" tables.md; \
	mkdir e; if "$$mp" compare --data e --out e/c.csv 2> err.txt; then exit 1; fi; \
	test "$$(wc -l < err.txt)" -le 3 && test ! -e e/c.csv; \
	"$$mp" run -m 4 -f 100 -l 5 -T 0.5 -o m4.parquet > /dev/null; \
	if [ -z "$(QUICK)" ]; then \
		"$$mp" reproduce --out rep --data d > reproduce.log 2>&1 || { tail -40 reproduce.log; exit 1; }; \
		test -f rep/REPORT.html && test "$$(ls rep/figures/*.png | wc -l)" -ge 40; \
	fi; \
	echo "wheel-check: $$(ls "$$tmp"/dist) installs and runs from an empty folder$(if $(QUICK), (QUICK=1: without reproduce))"

# The whole pipeline (musclepipe.analysis.stages): compile; the three sweeps into $(DATA); what
# reads each (analyze -> compare, claims, quick release, figures), sensitivity and identify-design,
# two stages at a time (2 cores); then the report.  `musclepipe reproduce --dry-run` lists them.
DATA ?= data
MP := $(BIN)/musclepipe

reproduce: setup
	$(MP) reproduce --out reports --data $(DATA)

# Single stages of `reproduce`, each after what it reads.  The sweeps (each a no-op once its runs
# are in $(DATA)); the thesis sweep writes its rerun recording.
sweep-thesis: setup
	$(MP) sweep thesis --data $(DATA) --rrd reports/thesis.rrd

sweep-quick-release: setup
	$(MP) sweep quick-release --data $(DATA)

sweep-figures: setup
	$(MP) sweep figures --data $(DATA)

claims: sweep-thesis
	$(MP) tables --claims --data $(DATA) --out reports/claims.md --csv reports/claims.csv

figures: sweep-thesis sweep-figures sweep-quick-release
	$(MP) figures --data $(DATA) --out reports/figures

quick-release: sweep-quick-release
	$(MP) quick-release --out reports --data $(DATA)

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

# Sobol indices of the thesis's quantities (configs/sensitivity-thesis.toml: N = 256, summary rows only;
# docs/sensitivity.md, its cost in docs/performance.md), in their own data directory: `analyze` (running
# beside it) then reads the same rows every time
sensitivity: setup
	$(MP) sensitivity sensitivity-thesis --data $(DATA)/sensitivity --out reports/sensitivity

# The quick-release protocol designed for `identify` (docs/identify.md; ~3 min), read by the report
identify-design: setup
	$(MP) identify-design --out reports/identify-design

bench: setup
	$(BIN)/python benchmarks/bench_kernel.py
	$(BIN)/python benchmarks/bench_cli.py

clean:
	rm -rf $(VENV) reports/tables.md reports/claims.* reports/comparison.csv reports/figures reports/quick_release* reports/thesis.rrd reports/REPORT.* reports/screenshots \
		reports/sensitivity reports/identify-design
