"""Sweeps at the same time on one data directory: one summary row per run, one file and one
checksum sidecar that agree, and ``verify`` finding (``--repair`` removing) repeated rows.

Each sweep is its own ``musclepipe sweep`` process, started together with the other, so they
race as ``make -j2 reproduce`` makes them race; the rows are counted with each reader the README
names (pandas, pyarrow.dataset; DuckDB and polars where installed: neither is a dependency).
"""

from __future__ import annotations

import importlib.util
import subprocess
import sys
from pathlib import Path

import pandas as pd
import pyarrow.dataset as ds
import pytest
from conftest import cli_in_process

from musclepipe.pipeline import expand, load_config
from musclepipe.pipeline.duplicates import find_duplicates
from musclepipe.pipeline.summaries import read_summaries, summary_files, write_summaries

CONFIG = """
[sweep]
name = "{name}"
models = 4
frequencies = [20, 40, 60, 80, 100]
loads = {{start = {start}, stop = {stop}, step = 1.0}}
duration = 0.2
[sweep.output]
traces = {traces}
"""


def cli(*args):
    return [sys.executable, "-m", "musclepipe.cli.main", *map(str, args)]


def _config(tmp: Path, name: str, stop: float, traces: bool = False, start: float = 0.0) -> Path:
    p = tmp / f"{name}.toml"
    p.write_text(CONFIG.format(name=name, start=start, stop=stop, traces=str(traces).lower()))
    return p


def _at_once(*commands, timeout: float = 240):
    """Start every command, then wait for all: [(returncode, stdout, stderr)]."""
    procs = [subprocess.Popen(c, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True) for c in commands]
    outs = [p.communicate(timeout=timeout) for p in procs]
    return [(p.returncode, *o) for p, o in zip(procs, outs)]


def row_counts(data: Path) -> dict[str, int]:
    """Rows of DIR/summary as each README reader counts them."""
    summary = data / "summary"
    counts = {"pandas": len(pd.read_parquet(summary)), "pyarrow.dataset": ds.dataset(summary).count_rows()}
    if importlib.util.find_spec("duckdb"):
        import duckdb

        counts["duckdb"] = duckdb.sql(f"SELECT count(*) FROM '{summary}/*.parquet'").fetchone()[0]
    if importlib.util.find_spec("polars"):
        import polars as pl

        counts["polars"] = pl.read_parquet(f"{summary}/*.parquet").height
    return counts


@pytest.mark.parametrize("attempt", range(3))
def test_two_overlapping_sweeps_at_once_leave_one_row_per_run(tmp_path, attempt):
    """40 and 25 runs, 20 of them shared (the issue's case): 45 rows, whatever the readers."""
    a = _config(tmp_path, "forty", 8.0)  # 5 frequencies x loads 0-7 N
    b = _config(tmp_path, "twentyfive", 9.0, start=4.0)  # x loads 4-8 N: 5 x 4 shared
    ids = {r.run_id for c in (a, b) for r in expand(load_config(c))}
    assert len(ids) == 45
    data = tmp_path / "data"
    results = _at_once(*(cli("sweep", c, "--data", data, "--jobs", "1", "--chunk-size", "3") for c in (a, b)))
    for code, out, err in results:
        assert code == 0, err
        assert "0 failed, 0 missing" in out
    assert set(row_counts(data).values()) == {45}, row_counts(data)
    # the one that waited computed only what the other had not
    computed = sorted(int(out.split(" computed")[0].rsplit(" ", 1)[1]) for _, out, _ in results)
    assert sum(computed) == 45, results
    assert set(pd.read_parquet(data / "summary").run_id) == ids
    assert find_duplicates(data).rows == 0


@pytest.mark.parametrize("attempt", range(3))
def test_two_identical_sweeps_at_once_leave_files_and_sidecars_that_agree(tmp_path, attempt):
    cfg = _config(tmp_path, "same", 3.0, traces=True)  # 15 runs, with traces
    data = tmp_path / "data"
    results = _at_once(*(cli("sweep", cfg, "--data", data, "--jobs", "2", "--chunk-size", "2") for _ in range(2)))
    for code, out, err in results:
        assert code == 0, err
    assert sorted("15 computed" in out for _, out, _ in results) == [False, True], results
    v = cli_in_process("verify", "--data", data)
    assert v.returncode == 0, (v.stdout, v.stderr)
    n_files = 15 + len(summary_files(data)) + 1  # trace files, summary files, the manifest
    assert f"{n_files} sound, 0 damaged" in v.stdout
    assert set(row_counts(data).values()) == {15}


def test_verify_reports_repeated_rows_and_repair_leaves_one_per_run(tmp_path):
    """A directory written by two sweeps without the lock (an older musclepipe): the rows of
    three runs in two files."""
    cfg = _config(tmp_path, "dups", 2.0)  # 10 runs
    data = tmp_path / "data"
    r = cli_in_process("sweep", cfg, "--data", data, "--jobs", "1")
    assert r.returncode == 0, r.stderr
    table = read_summaries(data)
    whole = table.to_pylist()
    assert len(whole) == 10
    # the same rows in other files (of 4 and 5 runs: no chunk of this sweep has as many)
    write_summaries(data, whole[:4], {"sweep": {"name": "another"}})
    write_summaries(data, whole[2:7], {"sweep": {"name": "a third"}})
    assert set(row_counts(data).values()) == {19}
    v = cli_in_process("verify", "--data", data)
    assert v.returncode == 1
    assert "9 duplicate summary rows (7 runs with more than one row, in " in v.stderr
    assert "verify --repair" in v.stderr
    v = cli_in_process("verify", "--data", data, "--repair")
    assert v.returncode == 0, v.stderr
    assert "removed 9 duplicate summary rows" in v.stdout
    assert set(row_counts(data).values()) == {10}
    after = pd.read_parquet(data / "summary").sort_values("run_id").reset_index(drop=True)
    before = table.to_pandas().sort_values("run_id").reset_index(drop=True)
    pd.testing.assert_frame_equal(after, before, check_exact=True)  # the rows kept are the rows
    v = cli_in_process("verify", "--data", data)
    assert v.returncode == 0 and "duplicate" not in v.stdout + v.stderr, (v.stdout, v.stderr)


def test_rows_repeated_by_files_written_since_a_sweep_began_are_counted():
    """What a Dask sweep checks at its end (a retried or orphaned task's file): only the files
    written since it began are read."""
    import tempfile

    import numpy as np

    from musclepipe.pipeline.duplicates import repeated_since
    from musclepipe.pipeline.plan import summarised_u64

    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        data = tmp / "data"
        r = cli_in_process("sweep", _config(tmp, "since", 2.0), "--data", data, "--jobs", "1")
        assert r.returncode == 0, r.stderr
        rows = read_summaries(data).to_pylist()
        before = {f.name for f in summary_files(data)}
        summarised = summarised_u64(data)
        assert repeated_since(data, before, summarised) == 0
        write_summaries(data, rows[:4], {})  # 4 runs summarised before the sweep began
        assert repeated_since(data, before, summarised) == 4
        write_summaries(data, rows[3:5], {})  # 2 more, one of them also in the file above
        assert repeated_since(data, before, summarised) == 4 + 2 + 1
        assert repeated_since(data, before, np.zeros(0, dtype=np.uint64)) == 1  # within the new files
