"""`musclepipe run` refuses what it cannot do in one line, before any work,
and writes its outputs all or none: no traceback (_ArrayMemoryError, UnicodeEncodeError), no
folder created silently, no Parquet file left behind when the recording fails."""

from __future__ import annotations

import errno
import os
import subprocess
import sys

import numpy as np
import pyarrow.parquet as pq
import pytest
from conftest import cli_in_process
from typer.testing import CliRunner

import musclepipe.analysis.recording as recording
from musclepipe.cli.main import app
from musclepipe.numerics.solve import simulate

CLI = [sys.executable, "-m", "musclepipe.cli.main"]
RUN = ["run", "-m", "1", "-f", "100", "-T", "0.02"]


def _run(*args, env=None):
    return cli_in_process(*args, env=env)


def one_error_line(r) -> str:
    assert r.stderr.count("\n") == 1 and r.stderr.startswith("error: "), r.stderr
    assert "Traceback" not in r.stderr
    return r.stderr


@pytest.mark.parametrize("duration, budget, needs", [("1e6", "12G", "needs 2 TB"), ("5000", "4G", "needs 10 GB")])
def test_a_run_beyond_the_memory_budget_is_one_line_exit_2(tmp_path, duration, budget, needs):
    """Held whole (a .mat file): refused.  A .parquet or .csv --out streams (tests/test_stream.py)."""
    out = tmp_path / "x.mat"
    r = _run("run", "-m", "1", "-f", "100", "--duration", duration, "-o", str(out),
             env={"MUSCLEPIPE_MEMORY_BUDGET": budget})
    assert r.returncode == 2
    assert needs in one_error_line(r) and "the budget is" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_out_in_a_missing_folder_is_refused_and_nothing_is_created(tmp_path):
    out = tmp_path / "no" / "such" / "x.parquet"
    r = _run(*RUN, "-o", str(out))
    assert r.returncode == 2
    assert "does not exist" in one_error_line(r) and str(tmp_path / "no" / "such") in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_rrd_in_a_missing_folder_is_refused_before_the_run(tmp_path):
    r = _run(*RUN, "-o", str(tmp_path / "x.parquet"), "--rrd", str(tmp_path / "full" / "x.rrd"))
    assert r.returncode == 2
    assert "--rrd" in one_error_line(r) and "does not exist" in r.stderr
    assert list(tmp_path.iterdir()) == []


def test_a_recording_that_fails_leaves_no_parquet_file(tmp_path, monkeypatch):
    def disk_full(df, path, **kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(recording, "write_recording", disk_full)
    out, rrd = tmp_path / "x.parquet", tmp_path / "x.rrd"
    r = CliRunner().invoke(app, [*RUN, "-o", str(out), "--rrd", str(rrd)])
    assert r.exit_code == 2
    assert r.stderr == f"error: cannot write --rrd {str(rrd)!r}: No space left on device; nothing was written\n"
    assert list(tmp_path.iterdir()) == []


def test_a_failed_write_leaves_an_existing_file_as_it_was(tmp_path, monkeypatch):
    out = tmp_path / "x.parquet"
    assert _run(*RUN, "-o", str(out)).returncode == 0
    before = out.read_bytes()

    def disk_full(df, path, **kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(recording, "write_recording", disk_full)
    r = CliRunner().invoke(app, ["run", "-m", "2", "-f", "20", "-T", "0.02", "-o", str(out), "--rrd",
                                 str(tmp_path / "x.rrd")])
    assert r.exit_code == 2
    assert out.read_bytes() == before and sorted(p.name for p in tmp_path.iterdir()) == ["x.parquet"]


def test_a_path_that_is_not_utf8_is_one_line(tmp_path):
    out = os.path.join(os.fsencode(tmp_path), b"\xff.parquet")
    r = subprocess.run([*CLI, *RUN, "-o", out], capture_output=True, text=True, timeout=300)
    assert r.returncode == 2
    assert "not UTF-8" in one_error_line(r) and "--out" in r.stderr
    assert os.listdir(os.fsencode(tmp_path)) == []


def test_run_still_writes_both_outputs(tmp_path):
    out, rrd = tmp_path / "x.parquet", tmp_path / "x.rrd"
    r = _run(*RUN, "-o", str(out), "--rrd", str(rrd))
    assert r.returncode == 0, r.stderr
    frame = pq.read_table(out).to_pandas()
    want = simulate(1, 100, duration=0.02)
    assert len(frame) == 201 and np.array_equal(frame.se_force_N.to_numpy(), want.se_force_N.to_numpy())
    recorded = recording.read_back(rrd)
    (forces,) = [v for k, v in recorded.items() if k.endswith("/forces")]
    expected = want[["se_force_N", "se_left_force_N", "ce_force_N"]].to_numpy()
    assert np.array_equal(forces, expected)  # the recording holds the run's samples, bit for bit
    assert sorted(p.name for p in tmp_path.iterdir()) == ["x.parquet", "x.rrd"]
