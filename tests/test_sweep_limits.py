"""Resource limits of a sweep, checked before any work: the run count (counted from
the axes, before a run is made; ``--max-runs`` raises it) and the nesting of configs and
overrides (no RecursionError, one line, exit 2): a 10^7-run grid's ``--dry-run``, a TOML array
or table nested 100,000 deep, a 10,000-part dotted key and a 900-deep override."""

from __future__ import annotations

import subprocess
import sys
import time
from pathlib import Path

import pytest
from typer.testing import CliRunner

from musclepipe.cli.main import app
from musclepipe.pipeline import expand, load_config
from musclepipe.pipeline.config import MAX_NESTING
from musclepipe.pipeline.errors import ConfigError
from musclepipe.pipeline.expand import MAX_RUNS, count_runs

SMALL = '[sweep]\nname = "small"\nmodels = [1, 4]\nfrequencies = [20, 60, 100]\nloads = [0.0, 1.0]\nduration = 0.1\n'
#: 9 x 5 x 1,000 x 250 = 11,250,000 runs, from short axes (so only the product is big)
BIG = ('[sweep]\nname = "big"\nmodels = [1, 2, 3, 4, 5, 6, 7, 8, 9]\nfrequencies = [20, 40, 60, 80, 100]\n'
       'loads = {start = 0, stop = 10, num = 1000}\n[sweep.set]\nse_stiffness = {start = 1000, stop = 3500, step = 10}\n')


def _sweep(*args):
    return CliRunner().invoke(app, ["sweep", *map(str, args)])


def _one_error_line(r, *words) -> str:
    """Exit 2, one line ``error: ...`` on stderr naming ``words``; no traceback."""
    assert r.exit_code == 2, (r.exit_code, r.output[-2000:], r.exception)
    lines = r.stderr.splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), r.stderr[-2000:]
    assert len(lines[0]) < 400 and "Traceback" not in r.output and "RecursionError" not in r.output
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


# ----------------------------------------------------------------------------- run count


def test_a_huge_grid_is_counted_not_expanded_and_refused_in_a_second(tmp_path):
    cfg = tmp_path / "big.toml"
    cfg.write_text(BIG)
    assert count_runs(load_config(cfg)) == 11_250_000  # 9 x 5 x 1000 x 250, each axis's own length
    t0 = time.perf_counter()
    # the child's own peak: VmHWM of its address space (ru_maxrss would not do: RUSAGE_CHILDREN is
    # the session's largest child, and Linux carries a process's ru_maxrss across fork and exec)
    peak_file = tmp_path / "peak_kb"
    child = ("import atexit, re, sys; from musclepipe.cli.main import main; "
             f"atexit.register(lambda: open({str(peak_file)!r}, 'w').write("
             "re.search(r'VmHWM:\\s+(\\d+) kB', open('/proc/self/status').read()).group(1))); "
             "sys.argv = ['musclepipe', *sys.argv[1:]]; main()")
    r = subprocess.run([sys.executable, "-c", child, "sweep", cfg, "--data", tmp_path / "D", "--dry-run"],
                       capture_output=True, text=True, timeout=120)
    wall = time.perf_counter() - t0
    peak_mb = int(peak_file.read_text()) / 1024
    assert r.returncode == 2 and r.stdout == "", (r.returncode, r.stdout[-500:], r.stderr[-2000:])
    assert r.stderr.count("\n") == 1 and "Traceback" not in r.stderr, r.stderr[-2000:]
    assert "big.toml: sweep big has 11,250,000 runs" in r.stderr and "--max-runs 11250000" in r.stderr, r.stderr
    assert not (tmp_path / "D").exists()
    # the CLI's own start-up is most of it (~1-2 s idle; the machine may be loaded)
    assert wall < 60, wall
    assert peak_mb < 1500, peak_mb  # expanded, 11 M runs would take ~16 GB


def test_max_runs_raises_or_lowers_the_limit(tmp_path):
    cfg = tmp_path / "small.toml"
    cfg.write_text(SMALL)  # 2 x 3 x 2 = 12 runs
    _one_error_line(_sweep(cfg, "--dry-run", "--max-runs", "11"), "small.toml", "12 runs", "limit of 11",
                    "--max-runs 12")
    r = _sweep(cfg, "--dry-run", "--max-runs", "12")
    assert r.exit_code == 0 and "# sweep small: 12 runs" in r.stdout, r.output
    # overrides count: loads=0,1,2,3 makes it 24
    _one_error_line(_sweep(cfg, "loads=0,1,2,3", "--dry-run", "--max-runs", "20"), "24 runs")
    _one_error_line(_sweep(cfg, "--dry-run", "--max-runs", "0"), "--max-runs")
    _one_error_line(_sweep(cfg, "--dry-run", "--max-runs", "many"), "--max-runs")


def test_the_library_refuses_before_expanding_and_the_default_is_a_million(tmp_path):
    cfg = tmp_path / "big.toml"
    cfg.write_text(BIG)
    c = load_config(cfg)
    t0 = time.perf_counter()
    with pytest.raises(ConfigError, match=r"has 11,250,000 runs .*more than the limit of 1,000,000"):
        expand(c)
    assert time.perf_counter() - t0 < 5  # refused from the count: 11 M runs take minutes to make
    assert MAX_RUNS == 1_000_000
    small = tmp_path / "small.toml"
    small.write_text(SMALL)
    assert len(expand(load_config(small), max_runs=12)) == 12 == count_runs(load_config(small))
    with pytest.raises(ConfigError, match="12 runs"):
        expand(load_config(small), max_runs=11)


# ----------------------------------------------------------------------------- nesting

HEAD = '[sweep]\nname = "deep"\nmodels = 1\nfrequencies = 20\n'


@pytest.mark.parametrize("kind, body", [
    ("array", "loads = " + "[" * 100_000 + "]" * 100_000 + "\n"),
    ("inline table", "x = " + "{a = " * 100_000 + "1" + "}" * 100_000 + "\n"),
    ("dotted key", ".".join(["a"] * 10_000) + " = 1\n"),
    ("table header", "[" + ".".join(["a"] * 10_000) + "]\n"),
    ("array of 200", "loads = " + "[" * 200 + "1" + "]" * 200 + "\n"),  # parses, then too deep
])
def test_a_deeply_nested_config_is_one_line(tmp_path, kind, body):
    cfg = tmp_path / "deep.toml"
    cfg.write_text(HEAD + body)
    t0 = time.perf_counter()
    line = _one_error_line(_sweep(cfg, "--data", tmp_path / "D"), "deep.toml", "nested too deeply")
    assert time.perf_counter() - t0 < 10, kind  # tomllib is quadratic in a dotted key's length
    assert f"at most {MAX_NESTING}" in line
    assert not (tmp_path / "D").exists()


def test_nesting_within_the_limit_is_judged_on_its_meaning(tmp_path):
    cfg = tmp_path / "ok.toml"
    cfg.write_text(HEAD + "loads = " + "[" * 8 + "1" + "]" * 8 + "\n")
    _one_error_line(_sweep(cfg, "--dry-run"), "loads[0]", "expected a single value")
    cfg.write_text(HEAD + 'description = "a.b.c.d.e.f.g.h.i.j.k.l.m.n.o.p.q.r.s.t.u.v.w.x.y.z.1.2.3.4.5.6.7"\n')
    assert _sweep(cfg, "--dry-run").exit_code == 0  # dotted words in a string are no key
    cfg.write_text(HEAD + ".".join(["a"] * (MAX_NESTING + 1)) + " = 1\n")  # parsed, then refused
    _one_error_line(_sweep(cfg, "--dry-run"), "nested too deeply")
    cfg.write_text(HEAD + 'loads = [0.5, 1.5, 2.5, 3.5, 4.5, 5.5, 6.5, 7.5, 8.5, 9.5, 10.5, 11.5, 12.5, 13.5, 14.5, 15.5,'
                   ' 16.5, 17.5, 18.5, 19.5, 20.5, 21.5, 22.5, 23.5, 24.5, 25.5, 26.5, 27.5, 28.5, 29.5, 30.5, 31.5, 32.5]\n')
    r = _sweep(cfg, "--dry-run")
    assert r.exit_code == 0 and "33 runs" in r.stdout, r.output  # numbers' points are not dotted keys


@pytest.mark.parametrize("override", [
    "models=" + "[" * 900 + "1" + "]" * 900,
    "models=" + "choice(" * 900 + "1" + ")" * 900,
    "loads=" + "{a:" * 900 + "1" + "}" * 900,
    ".".join(["a"] * 10_000) + "=1",
    "models=" + "[" * 100_000,
])
def test_a_deeply_nested_override_is_one_line(tmp_path, override):
    cfg = tmp_path / "ok.toml"
    cfg.write_text(HEAD)
    line = _one_error_line(_sweep(cfg, override, "--dry-run"), "override '")
    assert "deep" in line or "dotted parts" in line


def test_overrides_within_the_limit_still_parse(tmp_path):
    cfg = tmp_path / "ok.toml"
    cfg.write_text(HEAD)
    r = _sweep(cfg, "loads=choice(choice(0,1),choice(2,3))", "end='[held-then-free]'", "--dry-run")  # brackets in quotes
    assert r.exit_code == 2 and "end '[held-then-free]' is not one of" in r.stderr, r.output
    r = _sweep(cfg, "loads=choice(choice(0,1),choice(2,3))", "--dry-run")
    assert r.exit_code == 0 and "4 runs" in r.stdout, r.output
