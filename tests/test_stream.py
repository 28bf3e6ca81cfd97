"""A run longer than memory streams to disk.  The kernel resumes a run from
the state the slice before left, so a run cut into slices gives the samples of the run in one
call, bit for bit, wherever the cuts fall; the file written slice by slice equals the in-memory
path's; the points come off the stream; ``musclepipe run`` streams past the budget with bounded
memory and stops on a signal leaving nothing."""

from __future__ import annotations

import math
import os
import re
import signal
import subprocess
import sys
import time

import numpy as np
import pyarrow.parquet as pq
import pytest

import musclepipe as mp
from musclepipe import InputError, SimulationDiverged
from musclepipe.numerics.sliced import SlicedRun, StreamPoints
from musclepipe.pipeline.export import write_frame
from musclepipe.pipeline.io import read_metadata, read_table
from musclepipe.pipeline.stream import PROJECT_AFTER, simulate_to

#: Model 9 released at 0.15 s (sample 1500), so a 0.3-s run holds, releases and moves on.
RELEASE = {"release_time": 0.15}
#: Slice sizes: every sample its own call, cuts inside every 60 Hz train (a period is 166.7
#: samples), and (500) a cut exactly at Model 9's release sample.
SIZES = (1, 97, 500, 997)


def _case(m: int) -> dict:
    return dict(model=m, frequency=60, load=2.0, duration=0.3, overrides=RELEASE if m == 9 else None)


def _kwargs(case: dict) -> dict:
    return {k: v for k, v in case.items() if k not in ("model", "frequency")}


def _whole(case: dict, **kw) -> np.ndarray:
    df = mp.simulate(case["model"], case["frequency"], **_kwargs(case), **kw)
    return df.drop(columns="time_s").to_numpy(dtype=np.float64).T  # (columns, samples)


def _sliced(case: dict, size: int, **kw) -> np.ndarray:
    run = SlicedRun(case["model"], case["frequency"], **_kwargs(case), **kw)
    parts, k_next = [], 0
    for k0, rows in run.slices(size):
        assert k0 == k_next
        parts.append(rows.copy())  # the buffer is the next slice's
        k_next = k0 + rows.shape[1]
    assert k_next == run.n_samples
    return np.concatenate(parts, axis=1)


@pytest.mark.parametrize("m", range(1, 10))
def test_a_run_in_slices_is_the_whole_run_bit_for_bit(m):
    case = _case(m)
    whole = _whole(case)
    for size in SIZES:
        got = _sliced(case, size)
        assert got.shape == whole.shape
        assert np.array_equal(got, whole, equal_nan=True), (m, size, np.argwhere(~((got == whole) | np.isnan(whole)))[:3])


def test_model_8_reaches_its_hard_stop_inside_the_sliced_span():
    """The hard stop (Model 8) engages in this run, so the cuts fall before, at and after it."""
    case = dict(_case(8), duration=0.3)
    df = mp.simulate(8, 60, load=2.0, duration=0.3)
    stop = df.attrs["musclepipe"]["parameters"]["spindle_se_stop_length"] * 1e3
    ls = df["spindle_se_length_mm"].to_numpy()
    at_stop = np.isclose(ls, stop, rtol=1e-12, atol=0.0)  # held at the stop length (parts.spindle)
    assert at_stop.any() and (~at_stop).any()
    assert np.array_equal(_sliced(case, 13), _whole(case), equal_nan=True)


def test_kept_columns_and_substeps_slice_alike():
    case = _case(7)
    cols = ("se_force_N", "ce_length_mm", "ia_rate_hz", "stimulus_count")
    for kw in ({"columns": cols}, {"columns": cols, "substeps": 3}, {"columns": ()}):
        assert np.array_equal(_sliced(case, 211, **kw), _whole(case, **kw), equal_nan=True), kw


def test_a_diverging_run_raises_at_its_slice_with_simulate_s_message():
    kw = dict(overrides={"pe_damping": 500.0}, substeps=1, duration=0.2)
    with pytest.raises(SimulationDiverged) as whole:
        mp.simulate(1, 100, **kw)
    with pytest.raises(SimulationDiverged) as sliced:
        for _ in SlicedRun(1, 100, **kw).slices(50):
            pass
    assert str(sliced.value) == str(whole.value) and sliced.value.time_s == whole.value.time_s


@pytest.mark.parametrize("m", range(1, 10))
def test_the_points_off_the_stream_equal_the_whole_frame_s(m):
    case = _case(m)
    df = mp.simulate(case["model"], case["frequency"], **_kwargs(case))
    run = SlicedRun(case["model"], case["frequency"], **_kwargs(case))
    points = StreamPoints(run)
    for k0, rows in run.slices(389):
        points.add(k0, rows)
    sat, end = mp.saturation_point(df), mp.ending_point(df)
    assert not math.isnan(sat) and not math.isnan(end)  # measured, for Model 9 over the hold
    assert (points.saturation_point(), points.ending_point()) == (sat, end)
    assert points.peak_se_force_N == float(df["se_force_N"].max())
    assert list(points.last) == list(run.columns)
    assert np.array_equal(list(points.last.values()), df.drop(columns="time_s").iloc[-1].to_numpy(float),
                          equal_nan=True)


@pytest.mark.parametrize("duration, overrides", [(0.05, None), (0.6, {"release_time": 1.0})],
                         ids=["shorter-than-the-window", "ends-before-the-release"])
def test_points_off_the_stream_are_nan_where_the_frame_s_are(duration, overrides):
    m = 9 if overrides else 4
    df = mp.simulate(m, 100, 1.0, duration, overrides)
    run = SlicedRun(m, 100, 1.0, duration, overrides)
    points = StreamPoints(run)
    for k0, rows in run.slices(77):
        points.add(k0, rows)
    assert math.isnan(mp.saturation_point(df)) and math.isnan(points.saturation_point())
    assert math.isnan(mp.ending_point(df)) and math.isnan(points.ending_point())


@pytest.mark.parametrize("m", (4, 8, 9))
def test_the_streamed_parquet_file_is_the_in_memory_one(tmp_path, m):
    case = _case(m)
    df = mp.simulate(case["model"], case["frequency"], **_kwargs(case))
    write_frame(df, tmp_path / "whole.parquet", {"command": "test"})
    got = simulate_to(tmp_path / "sliced.parquet", case["model"], case["frequency"], **_kwargs(case),
                      metadata={"command": "test"}, slice_samples=997)
    a, b = read_table(tmp_path / "whole.parquet"), read_table(tmp_path / "sliced.parquet")  # page checksums read
    assert b.schema.equals(a.schema, check_metadata=True)
    assert b.equals(a)
    assert pq.ParquetFile(tmp_path / "sliced.parquet").metadata.num_row_groups == math.ceil(len(df) / 997)
    assert (got.n_samples, got.saturation_point_N, got.ending_point_mm) == (len(df), mp.saturation_point(df),
                                                                           mp.ending_point(df))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["sliced.parquet", "whole.parquet"]  # no temporary left


def test_the_streamed_csv_file_is_the_in_memory_one_byte_for_byte(tmp_path):
    case = _case(9)
    df = mp.simulate(case["model"], case["frequency"], **_kwargs(case))
    write_frame(df, tmp_path / "whole.csv", {"command": "test"})
    simulate_to(tmp_path / "sliced.csv", case["model"], case["frequency"], **_kwargs(case),
                metadata={"command": "test"}, slice_samples=997)
    assert (tmp_path / "sliced.csv").read_bytes() == (tmp_path / "whole.csv").read_bytes()


def test_simulate_to_refuses_what_it_cannot_stream_in_one_line(tmp_path, monkeypatch):
    with pytest.raises(InputError, match=r"must end in \.parquet or \.csv"):
        simulate_to(tmp_path / "x.mat", 1, 100, duration=0.01)
    monkeypatch.setenv("MUSCLEPIPE_MEMORY_BUDGET", "1M")
    with pytest.raises(InputError, match="a slice of 1000 samples needs"):
        simulate_to(tmp_path / "x.parquet", 1, 100, duration=0.2, slice_samples=1000)
    with pytest.raises(InputError, match=r"musclepipe\.simulate_to\(path"):  # simulate names the way out
        mp.simulate(1, 100, duration=0.2)
    assert list(tmp_path.iterdir()) == []


def test_a_stream_without_the_points_columns_writes_them_and_gives_nan_points(tmp_path):
    got = simulate_to(tmp_path / "x.parquet", 4, 100, 5.0, 0.3, columns=["total_length_mm"], slice_samples=999)
    assert math.isnan(got.saturation_point_N) and math.isnan(got.ending_point_mm)
    assert read_table(tmp_path / "x.parquet").column_names == ["time_s", "total_length_mm"]
    assert got.last["total_length_mm"] == float(mp.simulate(4, 100, 5.0, 0.3)["total_length_mm"].iloc[-1])


def test_a_diverging_streamed_run_leaves_no_file(tmp_path):
    with pytest.raises(SimulationDiverged):
        simulate_to(tmp_path / "x.parquet", 1, 100, duration=0.2, overrides={"pe_damping": 500.0}, substeps=1,
                    slice_samples=100)
    assert list(tmp_path.iterdir()) == []


# ------------------------------------------------------------------------------- the CLI

PEAK = ("import atexit, re, sys; from musclepipe.cli.main import main; "
        "atexit.register(lambda: sys.stderr.write('VmHWM ' + re.search(r'VmHWM:\\s+(\\d+) kB', "
        "open('/proc/self/status').read()).group(1) + '\\n')); "
        "sys.argv = ['musclepipe', *sys.argv[1:]]; main()")


def _cli(*args, budget=None):
    env = dict(os.environ)
    env.pop("MUSCLEPIPE_MEMORY_BUDGET", None)
    if budget:
        env["MUSCLEPIPE_MEMORY_BUDGET"] = budget
    r = subprocess.run([sys.executable, "-c", PEAK, *map(str, args)], capture_output=True, text=True, timeout=600,
                       env=env)
    m = re.search(r"VmHWM (\d+)\n$", r.stderr)
    return r, r.stderr[:m.start()] if m else r.stderr, int(m.group(1)) * 1024 if m else None


@pytest.mark.slow
def test_run_past_the_budget_streams_with_bounded_memory_and_the_same_samples(tmp_path):
    """100 s of Model 1 held whole are 1,000,001 samples x 20 columns (160 MB; the in-memory
    path peaks ~200 MB above a short run): streamed, the peak stays within 40 MB of a 0.5-s run's."""
    short, _, base = _cli("run", "-m", 1, "-f", 100, "-T", 0.5, "-o", tmp_path / "short.parquet")
    assert short.returncode == 0, short.stderr
    r, err, peak = _cli("run", "-m", 1, "-f", 100, "-T", 100, "-o", tmp_path / "x.parquet", budget="100M")
    assert r.returncode == 0, r.stderr
    assert err.count("\n") == 1 and err.startswith("streaming: held whole it would need 201 MB, more than the memory "
                                                   "budget; writing ") and "in slices of 52,428 samples" in err, err
    full = 20 * 1_000_001 * 8
    assert peak - base < full / 4, (peak - base) / 1e6
    df = mp.simulate(1, 100, duration=100)
    write_frame(df, tmp_path / "ref.parquet")
    ref = read_table(tmp_path / "ref.parquet")
    got = read_table(tmp_path / "x.parquet")
    assert got.schema.equals(ref.schema) and got.equals(ref)
    meta = read_metadata(tmp_path / "x.parquet")
    assert {k: v for k, v in meta.items() if k != "command"} == df.attrs["musclepipe"]
    sat, end = mp.saturation_point(df), mp.ending_point(df)
    assert r.stdout == f"wrote {tmp_path / 'x.parquet'} (1000001 samples); saturation point {sat:.4f} N, " \
                       f"ending point {end:.4f} mm\n"


@pytest.mark.slow
def test_mat_and_rrd_past_the_budget_are_refused_in_one_line(tmp_path):
    for extra in (("-o", tmp_path / "x.mat"), ("-o", tmp_path / "x.parquet", "--rrd", tmp_path / "x.rrd")):
        r, err, _ = _cli("run", "-m", 1, "-f", 100, "-T", 50, *extra, budget="50M")
        assert r.returncode == 2 and err.count("\n") == 1 and err.startswith("error: duration 50 s needs 101 MB"), err
        assert "needs the whole run in memory; a .parquet or .csv --out without --rrd is written in slices" in err
    assert list(tmp_path.iterdir()) == []


@pytest.mark.slow
@pytest.mark.parametrize("sig, code, word", [(signal.SIGINT, 130, "interrupted"), (signal.SIGTERM, 143, "terminated")])
def test_a_streamed_run_stops_on_a_signal_and_leaves_nothing(tmp_path, sig, code, word):
    child = ("import signal; signal.signal(signal.SIGINT, signal.default_int_handler); "
             "from musclepipe.cli.main import main; main()")
    env = {**os.environ, "MUSCLEPIPE_MEMORY_BUDGET": "50M"}
    proc = subprocess.Popen([sys.executable, "-c", child, "run", "-m", "1", "-f", "100", "-T", "5000", "-o",
                             str(tmp_path / "x.parquet")], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)
    deadline = time.monotonic() + 120
    while not any(tmp_path.iterdir()) and time.monotonic() < deadline:  # the temporary file: it is writing
        time.sleep(0.1)
    time.sleep(0.5)
    proc.send_signal(sig)
    try:
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        proc.kill()
    assert proc.returncode == code, stderr
    assert stderr.splitlines()[-1] == f"error: {word}: stopped, nothing was written"
    assert stderr.startswith("streaming: ") and stderr.count("\n") == 2 and stdout == ""
    assert list(tmp_path.iterdir()) == []


def test_a_disk_that_fills_during_a_stream_is_one_line_and_leaves_nothing(tmp_path, monkeypatch):
    import errno

    import pyarrow.parquet
    from typer.testing import CliRunner

    from musclepipe.cli.main import app

    calls = []

    def write_table(self, table, row_group_size=None):
        calls.append(len(table))
        if len(calls) == 2:  # one row group written, then the disk is full
            raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(pyarrow.parquet.ParquetWriter, "write_table", write_table)
    monkeypatch.setenv("MUSCLEPIPE_MEMORY_BUDGET", "3M")  # 2 s: 5.3 MB held whole, slices of what fits in 3 MiB
    out = tmp_path / "x.parquet"
    r = CliRunner().invoke(app, ["run", "-m", "1", "-f", "100", "-T", "2", "-o", str(out)])
    assert r.exit_code == 2 and len(calls) == 2, r.output
    fit = (3 * 2**20 - ((1024 + 2 * 500) * 16 * 8 + 2**20)) // (1.25 * 20 * 8)  # (budget - kernel work) / sample
    assert f"in slices of {int(fit):,} samples" in r.stderr, r.stderr
    line = r.stderr.splitlines()[-1]
    assert line.startswith(f"error: cannot write {str(out)!r} (write): No space left on device; nothing was written")
    assert r.stderr.count("\n") == 2 and r.stderr.startswith("streaming: ")
    assert list(tmp_path.iterdir()) == []


@pytest.mark.parametrize("suffix", [".parquet", ".csv"])
def test_a_stream_that_would_outgrow_the_disk_stops_early_in_one_line(tmp_path, monkeypatch, suffix):
    """The file's size is projected from its first slices; a projection over the free space stops
    the stream at once (``run -T 1e6`` would otherwise fill the disk for hours), nothing left."""
    import shutil
    from collections import namedtuple

    usage = namedtuple("usage", "total used free")
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**9, 10**9 - 20_000, 20_000))
    out = tmp_path / f"x{suffix}"
    slices = []
    real = SlicedRun.slices

    def counted(self, size=None):
        for item in real(self, size):
            slices.append(item[0])
            yield item

    monkeypatch.setattr(SlicedRun, "slices", counted)
    with pytest.raises(InputError) as e:  # 10 s of Model 1: far more than 4 x 20 kB as a file
        simulate_to(out, 1, 100, duration=10.0, slice_samples=2000)
    msg = str(e.value)
    assert "\n" not in msg and "20 kB free" in msg and "nothing written" in msg, msg
    assert len(slices) == PROJECT_AFTER  # stopped once the projection is made, not at the disk's end
    assert list(tmp_path.iterdir()) == []
    # with room enough the same run is written whole
    monkeypatch.setattr(shutil, "disk_usage", lambda p: usage(10**12, 0, 10**12))
    assert simulate_to(out, 1, 100, duration=0.5, slice_samples=2000).n_samples == 5001
