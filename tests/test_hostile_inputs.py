"""Files and paths a command cannot take, each one line on stderr and exit 2.

A relations or ``--prior`` file that is not UTF-8 (``run``, ``sweep``, ``identify``), and a path
component over 255 bytes (``sweep``, ``status``, ``verify``, ``run --out``, ``identify``,
``sensitivity``): no UnicodeDecodeError or ENAMETOOLONG traceback.  The commands run in this
process as the console script runs them (``cli_in_process``, tests/conftest.py: ``main``'s
``run_app``, which tests/test_cli.py checks against the installed command), so the one line comes
from wherever the error is met.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from conftest import cli_in_process

ROOT = Path(__file__).resolve().parents[1]


def cli(*args, cwd=ROOT):
    return cli_in_process(*args, cwd=cwd)


def one_line(p, code: int = 2) -> str:
    assert p.returncode == code, (p.returncode, p.stderr[-2000:])
    assert "Traceback" not in p.stderr
    (line,) = p.stderr.splitlines()
    assert line.startswith("error: ")
    return line


@pytest.fixture
def trials(tmp_path):
    import numpy as np
    import pandas as pd

    t = np.arange(0.0, 1.0, 1e-3)
    frames = [pd.DataFrame({"trial": n, "frequency_hz": 100, "load_N": load, "release_time_s": 0.75, "time_s": t,
                            "total_length_mm": 100.0, "force_N": load}) for n, load in (("a", 2.0), ("b", 6.0))]
    path = tmp_path / "trials.parquet"
    pd.concat(frames).to_parquet(path)
    return path


LATIN1_TOML = b"# fv/fl tables of the caf\xe9 muscle\n[fv.100]\nvelocity_cm_s = [0, 1]\nfactor = [1, 1]\n"
LATIN1_CSV = b"relation,frequency_hz,x,factor\nfv,100,0,1\n# \xff\xfe\n"


@pytest.mark.parametrize("suffix, raw", [(".toml", LATIN1_TOML), (".csv", LATIN1_CSV)])
def test_run_with_relations_that_are_not_utf8_is_one_line(tmp_path, suffix, raw):
    rel = tmp_path / f"rel{suffix}"
    rel.write_bytes(raw)
    line = one_line(cli("run", "-m", "1", "-f", "100", "-T", "0.01", "-o", tmp_path / "x.parquet", "--relations", rel))
    assert f"relations file '{rel}' is not UTF-8 text (byte 0x" in line and "save it as UTF-8" in line
    assert not (tmp_path / "x.parquet").exists()


def test_sweep_with_relations_that_are_not_utf8_is_one_line(tmp_path):
    rel = tmp_path / "rel.toml"
    rel.write_bytes(LATIN1_TOML)
    cfg = tmp_path / "s.toml"
    cfg.write_text(f'[sweep]\nname = "u"\nmodels = 1\nfrequencies = 100\nloads = 0\nduration = 0.01\n'
                   f'relations = "{rel}"\n')
    line = one_line(cli("sweep", cfg, "--data", tmp_path / "d"))
    assert "relations file" in line and "is not UTF-8 text (byte 0xe9 on line 1)" in line
    assert not (tmp_path / "d").exists()


def test_identify_with_a_prior_that_is_not_utf8_is_one_line(tmp_path, trials):
    prior = tmp_path / "p.toml"
    prior.write_bytes(b"[fixed]\npe_rest_length = 0.04  # caf\xe9\n")
    line = one_line(cli("identify", trials, "--prior", prior, "--out", tmp_path / "out"))
    assert f"prior file '{prior}' is not UTF-8 text (byte 0xe9 on line 2)" in line
    assert not (tmp_path / "out").exists()


LONG = "n" * 300


@pytest.mark.parametrize("command", ["sweep", "status", "verify", "run --out", "run --rrd", "identify --out",
                                     "identify TRIALS", "sensitivity", "view"])
def test_a_path_component_over_255_bytes_is_one_line(tmp_path, trials, command):
    long = tmp_path / LONG
    args = {"sweep": ("sweep", ROOT / "configs" / "example.toml", "--data", long),
            "status": ("status", "--data", long), "verify": ("verify", "--data", long),
            "run --out": ("run", "-m", "1", "-f", "100", "-T", "0.01", "-o", f"{long}.parquet"),
            "run --rrd": ("run", "-m", "1", "-f", "100", "-T", "0.01", "-o", tmp_path / "x.parquet", "--rrd", f"{long}.rrd"),
            "identify --out": ("identify", trials, "--out", long, "--starts", "1"),
            "identify TRIALS": ("identify", f"{long}.csv", "--out", tmp_path / "out"),
            "sensitivity": ("sensitivity", ROOT / "configs" / "sensitivity-thesis.toml", "--data", long,
                            "--out", tmp_path / "out"),
            "view": ("view", f"{long}.rrd")}[command]
    line = one_line(cli(*args), code=2)
    assert re.search(r"the path component 'n{40}'\.\.\. is 30[0-8] bytes", line), line
    assert "255" in line and "shorter name" in line, line
    assert sorted(p.name for p in tmp_path.iterdir()) == ["trials.parquet"]
