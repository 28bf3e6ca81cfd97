"""Running sweeps: dataset layout, caching, failures, provenance, executors (pool, Dask)."""

from __future__ import annotations

import io
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pyarrow as pa
import pyarrow.dataset as ds
import pyarrow.parquet as pq
import pandas as pd
import pytest
from typer.testing import CliRunner

import musclepipe as mp
from musclepipe.cli.main import app
from musclepipe.cli.tabular import markdown_rows
from musclepipe.cli.progress import SweepProgress
from musclepipe.pipeline import (
    complete_ids,
    config_from_dict,
    dataset,
    expand,
    load_run,
    run_sweep,
    runs_index,
)
from musclepipe.pipeline.execute import plan_chunks

SMALL = """
[sweep]
name = "small"
models = 4
frequencies = [60, 100]
loads = [0.0, 2.5, 5.0]
duration = 0.2
[sweep.set]
se_stiffness = [1500, 3000]
"""
N_SMALL = 2 * 3 * 2
ROWS = 2001  # 0.2 s at 1e-4 s, both ends


def write_config(tmp_path: Path, text: str = SMALL, name: str = "small.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def sweep(*args, expect: int = 0):
    r = CliRunner().invoke(app, ["sweep", *map(str, args)])
    assert r.exit_code == expect, r.output
    return r


def bits(table: pa.Table) -> dict:
    """Column name -> raw bytes (NaN-safe, bit-exact comparison)."""
    out = {}
    for name in table.column_names:
        col = table.column(name).combine_chunks()
        if pa.types.is_dictionary(col.type):
            col = col.cast(pa.string())
            out[name] = col.to_pylist()
        else:
            out[name] = col.to_numpy(zero_copy_only=False).tobytes()
    return out


def data_bits(data: Path) -> dict:
    return {i: bits(pq.read_table(p)) for i, p in complete_ids(data).items()}


# ----------------------------------------------------------------------------- layout


def test_sweep_writes_one_hive_dataset_with_run_ids_and_provenance(tmp_path):
    cfg = write_config(tmp_path)
    data = tmp_path / "data"
    r = sweep(cfg, "--data", data, "--jobs", "2")
    assert f"{N_SMALL} computed, 0 already complete, 0 failed, 0 missing" in r.stdout
    assert r.stderr == ""  # no progress bar when stderr is not a terminal
    files = sorted((data / "runs").rglob("*.parquet"))
    assert len(files) == N_SMALL
    assert {f.parent.name for f in files} == {"frequency=60", "frequency=100"}
    assert {f.parent.parent.name for f in files} == {"model=4"}
    table = ds.dataset(data / "runs", partitioning="hive").to_table()  # exactly what the issue asks
    assert table.num_rows == N_SMALL * ROWS
    assert set(table.column("model").to_pylist()) == {4}
    ids = set(table.column("run_id").to_pylist())
    assert ids == {r.run_id for r in expand(config_from_dict({"sweep": _small_dict()}, path=None))}
    t2 = dataset(data).to_table(filter=ds.field("frequency") == 60)
    assert t2.num_rows == N_SMALL // 2 * ROWS and t2.schema.field("frequency").type == pa.int32()

    meta = json.loads(pq.read_schema(files[0]).metadata[b"musclepipe"])
    assert meta["run_id"] == files[0].stem and meta["run"]["model"] == 4
    assert meta["run"]["parameters"]["se_stiffness"] in (1500.0, 3000.0)
    assert meta["sweep"]["name"] == "small" and meta["sweep"]["overrides"] == []
    assert meta["sweep"]["config"] == str(cfg.resolve()) and len(meta["sweep"]["config_sha256"]) == 64
    prov = meta["provenance"]
    for key in ("host", "pid", "started", "finished", "wall_s", "git", "packages", "python", "musclepipe",
                "simulator_version", "command", "executor"):
        assert key in prov, key
    assert set(prov["git"]) == {"commit", "dirty", "changed"}
    assert {"numpy", "numba", "pandas", "pyarrow"} <= set(prov["packages"])
    assert prov["started"] <= prov["finished"] and prov["wall_s"] > 0


def _small_dict():
    import tomllib

    return tomllib.loads(SMALL)["sweep"]


def test_results_equal_simulate_bit_for_bit(tmp_path):
    data = tmp_path / "data"
    sweep(write_config(tmp_path), "--data", data, "--jobs", "1")
    idx = runs_index(data)
    assert len(idx) == N_SMALL
    row = idx[(idx.frequency_hz == 60) & (idx.load_N == 2.5) & (idx["set.se_stiffness"] == 3000.0)].iloc[0]
    df = load_run(data, row.run_id)
    ref = mp.simulate(4, 60, 2.5, 0.2, {"se_stiffness": 3000.0})
    for c in ref.columns:
        assert df[c].to_numpy().tobytes() == ref[c].to_numpy().tobytes(), c
    assert mp.saturation_point(df) == mp.saturation_point(ref)  # attrs come back with the frame
    assert (df.load_N == 2.5).all() and (df.run_id == row.run_id).all()


def test_rerun_skips_complete_runs_and_force_recomputes(tmp_path):
    cfg = write_config(tmp_path)
    data = tmp_path / "data"
    sweep(cfg, "--data", data, "models=4", "loads=0.0")
    before = {i: p.stat().st_mtime_ns for i, p in complete_ids(data).items()}
    assert len(before) == 4
    r = sweep(cfg, "--data", data)  # the full sweep: only the 8 missing runs
    assert "8 computed, 4 already complete" in r.stdout
    assert all(complete_ids(data)[i].stat().st_mtime_ns == t for i, t in before.items())
    r = sweep(cfg, "--data", data)
    assert f"0 computed, {N_SMALL} already complete" in r.stdout
    old = data_bits(data)
    r = sweep(cfg, "--data", data, "--force")
    assert f"{N_SMALL} computed, 0 already complete" in r.stdout
    assert any(complete_ids(data)[i].stat().st_mtime_ns != t for i, t in before.items())
    assert data_bits(data) == old


def test_failed_runs_are_recorded_the_sweep_goes_on_and_exits_1(tmp_path):
    # pe_damping = 500 with one RK4 step per interval diverges (README, Numerics); a duration
    # shorter than one sample period is a combination the core rejects (InputError)
    text = """
[sweep]
name = "failing"
models = 4
frequencies = 100
loads = [0.0, 1.0]
duration = [0.05, 0.00005]
substeps = 1
[sweep.set]
pe_damping = [49.0, 500.0]
"""
    data = tmp_path / "data"
    r = sweep(write_config(tmp_path, text), "--data", data, expect=1)
    assert "2 computed, 0 already complete, 6 failed, 0 missing" in r.stdout
    assert "diverged (NaN/inf state)" in r.stderr and "shorter than one filter_period" in r.stderr
    failed = sorted((data / "failed").glob("*.json"))
    assert len(failed) == 6
    rec = json.loads(failed[0].read_text())
    assert rec["error"] and rec["run"]["model"] == 4 and "provenance" in rec
    assert len(complete_ids(data)) == 2
    st = CliRunner().invoke(app, ["status", "--data", str(data), "-v"])
    assert st.exit_code == 0
    sweeps = markdown_rows(st.stdout)
    assert next(r for r in sweeps if r[0] == "failing")[2:6] == ["8", "2", "6", "0"]  # runs complete failed missing
    lost = [r for r in sweeps if len(r) == 5]  # -v: the table of runs not complete (sweep, run_id, state, run, error)
    assert len(lost) == 6 and all(r[2] == "failed" and r[4] for r in lost)
    r = sweep(write_config(tmp_path, text), "--data", data, expect=1)  # failures are retried
    assert "0 computed, 2 already complete, 6 failed" in r.stdout


def test_an_input_error_inside_a_chunk_fails_only_its_run(tmp_path, monkeypatch):
    import musclepipe.numerics.solve as solve

    real = solve.simulate_batch

    def picky(model, specs, *a, **kw):
        if any(s.load == 2.5 for s in specs):
            raise mp.InputError("load 2.5 N is not allowed in this test")
        return real(model, specs, *a, **kw)

    monkeypatch.setattr(solve, "simulate_batch", picky)
    cfg = config_from_dict({"sweep": _small_dict()})
    runs = expand(cfg)
    s = run_sweep(cfg, runs, tmp_path / "data", jobs=1, chunk_size=N_SMALL)
    assert s.computed == N_SMALL - 4 and len(s.failed) == 4
    assert all("load 2.5 N is not allowed" in err and run.load == 2.5 for run, err in s.failed)


def test_a_failed_summary_call_is_retried_a_kernel_call_at_a_time_then_run_by_run(tmp_path, monkeypatch):
    """A summaries-only chunk is one summarize_batch call; when it raises, its runs are tried
    again a kernel call's worth at a time, and only the piece that fails again run by run: one
    bad run fails alone, and the others are not each simulated alone."""
    import musclepipe.numerics.batch_summary as bs
    from musclepipe.pipeline.chunks import _pieces

    real, calls = bs.summarize_batch, []

    def picky(model, specs, *a, **kw):
        if (a[0] if a else kw.get("duration")) == 2.0:  # not the kernel's warm-up call
            calls.append(len(specs))
        if any(s.load == 2.5 for s in specs):
            raise mp.InputError("load 2.5 N is not allowed in this test")
        return real(model, specs, *a, **kw)

    monkeypatch.setattr(bs, "summarize_batch", picky)
    loads = [0.5 * i for i in range(100)]  # 2.5 among them
    cfg = config_from_dict({"sweep": {"name": "pieces", "models": 4, "frequencies": 100, "loads": loads,
                                      "duration": 2.0, "output": {"traces": False}}})
    runs = expand(cfg)
    pieces = list(_pieces(runs))
    assert len(pieces) > 1  # the chunk spans several kernel calls
    bad = next(p for p in pieces if any(r.load == 2.5 for r in p))
    s = run_sweep(cfg, runs, tmp_path / "data", jobs=1, chunk_size=len(runs))
    assert s.computed == len(runs) - 1 and [run.load for run, _ in s.failed] == [2.5]
    assert "load 2.5 N is not allowed" in s.failed[0][1]
    # the chunk, then each piece in turn, the failing one followed by its runs one at a time
    assert calls == [len(runs), *[n for p in pieces for n in [len(p), *([1] * len(p) if p is bad else [])]]]


def test_output_options_reduce_what_is_kept(tmp_path):
    text = SMALL.replace('name = "small"', 'name = "lean"') + """
[sweep.output]
every = 10
precision = "float32"
columns = ["total_length_mm", "se_force_N", "stimulus_count"]
"""
    data = tmp_path / "data"
    sweep(write_config(tmp_path, text), "--data", data, "models=4", "frequencies=100", "loads=2.5",
          "se_stiffness=1500")
    (path,) = complete_ids(data).values()
    t = pq.read_table(path)
    assert t.column_names == ["run_id", "load_N", "time_s", "total_length_mm", "se_force_N", "stimulus_count"]
    assert t.num_rows == 201 and t.schema.field("se_force_N").type == pa.float32()
    ref = mp.simulate(4, 100, 2.5, 0.2)
    assert np.array_equal(t.column("se_force_N").to_numpy(), ref.se_force_N.to_numpy()[::10].astype(np.float32))
    assert np.array_equal(t.column("time_s").to_numpy(), ref.time_s.to_numpy()[::10])


def test_status_per_sweep(tmp_path):
    cfg = write_config(tmp_path)
    data = tmp_path / "data"
    sweep(cfg, "--data", data, "frequencies=100")
    sweep(cfg, "--data", data, "loads=0.0")
    r = CliRunner().invoke(app, ["status", "--data", str(data)])
    assert r.exit_code == 0, r.output
    rows = [row for row in markdown_rows(r.stdout) if row[0] == "small"]
    assert sorted(row[2:6] for row in rows) == [["4", "4", "0", "0"], ["6", "6", "0", "0"]]
    # the full sweep has 12 runs: 8 complete (6 + 4 - 2 shared), 4 missing
    r = sweep(cfg, "--data", data, "--dry-run")
    assert "8 complete, 0 failed, 4 to run" in r.stdout
    bad = CliRunner().invoke(app, ["status", "--data", str(tmp_path / "nope")])
    assert bad.exit_code == 2 and bad.stderr.startswith("error: ")


def test_progress_bar_renders_on_a_terminal():
    from rich.console import Console

    buf = io.StringIO()
    p = SweepProgress("demo", console=Console(file=buf, force_terminal=True, width=120))
    assert p.enabled
    p.start(10, 2)
    p.advance(3, 1)
    p.stop()
    out = buf.getvalue()
    assert "demo" in out and "6/10" in out and "failed 1" in out and "runs/s" in out and "ETA" in out
    assert not SweepProgress("quiet", console=Console(file=io.StringIO())).enabled


@pytest.mark.parametrize("env,terminal", [({}, False), ({"FORCE_COLOR": "1"}, True), ({"TTY_COMPATIBLE": "1"}, True),
                                          ({"TTY_COMPATIBLE": "0", "FORCE_COLOR": "1"}, False)])
def test_progress_on_a_pipe_imports_no_rich_unless_rich_would_draw(env, terminal):
    """stderr a pipe: the bar and the spinner stay off without importing rich (a sweep's or
    analyze's start-up), unless an environment variable rich reads makes it a terminal."""
    import os

    code = ("import sys; from musclepipe.cli.progress import SweepProgress, busy; p = SweepProgress('x'); "
            "busy('y'); print(p.enabled, 'rich' in sys.modules)")
    clean = {k: v for k, v in os.environ.items() if k not in ("FORCE_COLOR", "TTY_COMPATIBLE")}
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env={**clean, **env})
    assert r.returncode == 0, r.stderr
    assert r.stdout.split() == [str(terminal), str(terminal)]  # rich imported only where it draws


# ----------------------------------------------------------------------------- executors


def test_chunks_group_runs_that_share_a_kernel_call():
    cfg = config_from_dict({"sweep": dict(_small_dict(), duration=[0.2, 0.3], set={"pe_damping": [49.0, 60.0]})})
    runs = expand(cfg)
    chunks = plan_chunks(runs, "/x", False, {}, workers=2, chunk_size=100)
    assert sum(len(c.runs) for c in chunks) == len(runs)
    for c in chunks:
        assert len({r.group_key() for r in c.runs}) == 1
    # fine_window depends on pe_damping: 49 and 60 N s/m cannot share a call
    assert len(chunks) == 4


@pytest.mark.slow
def test_same_results_bit_for_bit_whatever_the_executor_and_chunking(tmp_path):
    from distributed import LocalCluster

    cfg = config_from_dict({"sweep": dict(_small_dict(), set={"se_stiffness": [1500.0, 3000.0], "pe_damping": [49.0, 60.0]})})
    runs = expand(cfg)
    serial = run_sweep(cfg, runs, tmp_path / "serial", jobs=1, chunk_size=len(runs))
    pool = run_sweep(cfg, runs, tmp_path / "pool", jobs=2, chunk_size=1)
    assert serial.ok and pool.ok and "process pool (2 workers)" in pool.executor
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=False, protocol="tcp", host="127.0.0.1",
                      dashboard_address=None) as cluster:
        dask = run_sweep(cfg, runs, tmp_path / "dask", dask_cluster=cluster, chunk_size=3)
    assert dask.ok and dask.executor.startswith("dask tcp://127.0.0.1:")
    ref = data_bits(tmp_path / "serial")
    assert len(ref) == len(runs)
    assert data_bits(tmp_path / "pool") == ref
    assert data_bits(tmp_path / "dask") == ref


@pytest.mark.slow
def test_dask_local_cluster_and_scheduler_from_the_command_line(tmp_path):
    """--dask-local starts a process LocalCluster on 127.0.0.1; --scheduler joins an existing one."""
    from distributed import LocalCluster

    cfg = write_config(tmp_path)
    sweep(cfg, "--data", tmp_path / "local", "--jobs", "1")
    r = subprocess.run([sys.executable, "-m", "musclepipe.cli.main", "sweep", str(cfg), "--data", str(tmp_path / "dl"),
                        "--dask-local", "2"], capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    assert "dask tcp://127.0.0.1:" in r.stdout and "(2 workers)" in r.stdout
    with LocalCluster(n_workers=1, threads_per_worker=2, processes=False, protocol="tcp", host="127.0.0.1",
                      dashboard_address=None) as cluster:
        r2 = subprocess.run([sys.executable, "-m", "musclepipe.cli.main", "sweep", str(cfg), "--data", str(tmp_path / "ds"),
                             "--scheduler", cluster.scheduler_address], capture_output=True, text=True, timeout=300)
    assert r2.returncode == 0, r2.stderr
    assert f"dask {cluster.scheduler_address} (1 workers)" in r2.stdout
    ref = data_bits(tmp_path / "local")
    assert data_bits(tmp_path / "dl") == ref and data_bits(tmp_path / "ds") == ref
    bad = subprocess.run([sys.executable, "-m", "musclepipe.cli.main", "sweep", str(cfg), "--data", str(tmp_path / "x"),
                          "--scheduler", "tcp://127.0.0.1:9"], capture_output=True, text=True, timeout=120)
    assert bad.returncode == 2 and bad.stderr.startswith("error: cannot connect to the Dask scheduler")
    assert len(bad.stderr.strip().splitlines()) == 1


def test_sweep_options_as_one_value_give_the_same_sweep(tmp_path):
    """run_sweep's options as keywords or as one SweepOptions value: the same runs and bits; both
    at once is refused."""
    from musclepipe.errors import InputError
    from musclepipe.pipeline import SweepOptions, config_from_dict, expand, run_sweep
    from musclepipe.pipeline.summaries import read_summaries

    cfg = config_from_dict({"sweep": {"name": "opts", "models": [1], "frequencies": [100], "loads": [0.0, 1.0],
                                      "duration": 0.1, "output": {"traces": False}}})
    a = run_sweep(cfg, expand(cfg), tmp_path / "a", jobs=1, chunk_size=1)
    b = run_sweep(cfg, None, tmp_path / "b", options=SweepOptions(jobs=1, chunk_size=1))
    assert (a.computed, b.computed) == (2, 2)
    rows = [read_summaries(tmp_path / d).to_pandas().sort_values("run_id").reset_index(drop=True) for d in ("a", "b")]
    pd.testing.assert_frame_equal(*rows, check_exact=True)
    assert run_sweep(cfg, None, tmp_path / "b", options=SweepOptions(force=True, jobs=1)).computed == 2
    with pytest.raises(InputError, match="not both"):
        run_sweep(cfg, None, tmp_path / "c", jobs=1, options=SweepOptions(jobs=1))
    assert not (tmp_path / "c").exists()
