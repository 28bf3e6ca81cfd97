"""`musclepipe analyze` and `compare`: from a real sweep dataset to the judged Tables 5.1-5.5."""

import subprocess
import sys

import pandas as pd
import pytest

from musclepipe.tables import comparison_rows

CLI = [sys.executable, "-m", "musclepipe.cli"]


def _cli(*args):
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=600)


@pytest.fixture(scope="module")
def data(tmp_path_factory):
    d = tmp_path_factory.mktemp("data")
    r = _cli("sweep", "configs/thesis.toml", "models=1,5,9", "--data", str(d), "--jobs", "2")
    assert r.returncode == 0, r.stderr
    r = _cli("analyze", "--data", str(d))
    assert r.returncode == 0, r.stderr
    return d


def test_compare_judges_every_cell_and_fails_on_the_known_deviation(data, tmp_path):
    out = tmp_path / "comparison.csv"
    r = _cli("compare", "--data", str(data), "--out", str(out))
    rows = pd.read_csv(out, keep_default_na=False)
    for col in ("table", "model", "frequency_hz", "quantity", "thesis", "reproduced", "deviation_pct",
                "tolerance_pct", "verdict"):
        assert col in rows.columns
    assert len(rows) == 25
    verdicts = dict(zip(zip(rows.table, rows.frequency_hz), rows.verdict))
    assert verdicts.pop((5.4, 80)) == "inconsistent"
    assert verdicts.pop((5.5, 60)) == "fail"  # -0.305 % against 0.300 %, see musclepipe/thesis.py
    assert set(verdicts.values()) == {"pass"}
    assert r.returncode == 1 and "Table 5.5, 60 Hz" in r.stderr


def test_dataset_path_agrees_with_fresh_runs(data):
    from musclepipe.analysis import compare

    via_data = compare(data)
    direct = pd.DataFrame(comparison_rows())
    assert (via_data.reproduced.to_numpy() == direct.reproduced.to_numpy()).all()  # same runs, same bits


def test_cells_without_a_thesis_run_are_missing(tmp_path):
    d = tmp_path / "d"
    assert _cli("sweep", "configs/thesis.toml", "models=1", "frequencies=100", "--data", str(d)).returncode == 0
    assert _cli("analyze", "--data", str(d)).returncode == 0
    r = _cli("compare", "--data", str(d), "--out", str(tmp_path / "c.csv"))
    rows = pd.read_csv(tmp_path / "c.csv")
    assert r.returncode == 1
    assert (rows.verdict == "missing").sum() == 23 and (rows.verdict == "pass").sum() == 2


def test_compare_before_analyze_is_a_one_line_error(tmp_path):
    r = _cli("compare", "--data", str(tmp_path))
    assert r.returncode == 2 and r.stderr.strip().count("\n") == 0 and "musclepipe analyze" in r.stderr
