"""A real Dask cluster: a ``dask scheduler`` and two ``dask worker`` processes on 127.0.0.1, a
sweep through ``musclepipe sweep --scheduler``, one worker SIGKILLed mid-sweep.

Dask reschedules the tasks of a lost worker on the workers left, so the sweep must end with
every run complete (exit 0, nothing lost or failed), each run written once, and the same
numbers, to the bit, as a local ``--jobs 1`` sweep of the same config.  Every process runs in
its own session and is stopped in the fixture's teardown; every wait is bounded (the whole test
by ``DEADLINE_S``), so the test cannot hang; if the test process itself is killed, the scheduler
exits when idle and the workers when their scheduler is gone.
"""

from __future__ import annotations

import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

from musclepipe.pipeline import complete_ids, expand, load_config
from musclepipe.pipeline.chunks import plan_chunks
from musclepipe.pipeline.io import read_metadata
from musclepipe.pipeline.store import stale_temp_files

pytestmark = pytest.mark.slow  # processes signalled or killed mid-sweep

CONFIG = """
[sweep]
name = "cluster"
models = 4
frequencies = [20, 40, 60, 80, 100]
loads = {start = 0.0, stop = 6.0, step = 0.1}  # stop excluded: 60 loads
duration = 0.5
"""
RUNS, ROWS = 300, 5001
#: the whole test ends by then or fails (a loaded 2-core machine takes ~60 s, an idle one ~25 s)
DEADLINE_S = 240
DASK = Path(sys.executable).with_name("dask")  # the venv's CLI entry point, beside its python


def cli(*args):
    return [sys.executable, "-m", "musclepipe.cli.main", *map(str, args)]


def _left(deadline: float) -> float:
    return max(1.0, deadline - time.monotonic())


def _wait_for(what: str, ready, deadline: float, procs=(), poll: float = 0.05) -> None:
    while not ready():
        for p in procs:
            if p.poll() is not None:
                pytest.fail(f"{what}: {p.args[:3]} exited with {p.returncode}")
        if time.monotonic() > deadline:
            pytest.fail(f"timed out waiting for {what}")
        time.sleep(poll)


def _stop(procs: list[subprocess.Popen]) -> None:
    """SIGTERM each process group, then SIGKILL what is left of it after 10 s."""
    for p in procs:
        try:
            os.killpg(p.pid, signal.SIGTERM)
        except ProcessLookupError:  # gone already (the killed worker; a scheduler that timed out idle)
            pass
    for p in procs:
        try:
            p.wait(timeout=10)
        except subprocess.TimeoutExpired:
            pass
        try:  # the whole group: a nanny's worker process may outlive its nanny by a moment
            os.killpg(p.pid, signal.SIGKILL)
        except ProcessLookupError:
            pass
        p.wait(timeout=10)


def _worker_pids(address: str, deadline: float) -> dict[str, int]:
    """Worker name -> pid of the process that runs its tasks (under its nanny), once both joined."""
    from distributed import Client

    with Client(address, timeout=30) as client:
        client.wait_for_workers(2, timeout=_left(deadline))
        return dict(client.run(lambda dask_worker: (dask_worker.name, os.getpid())).values())


@pytest.fixture
def cluster(tmp_path):
    """(address, [worker w0, worker w1] as Popen, {name: task pid}) of a loopback cluster."""
    for address, _, workers, pids in _cluster(tmp_path):
        yield address, workers, pids


@pytest.fixture
def cluster_and_scheduler(tmp_path):
    """(address, the scheduler as Popen) of a loopback cluster of two workers."""
    for address, scheduler, _, _ in _cluster(tmp_path):
        yield address, scheduler


def _cluster(tmp_path):
    assert DASK.exists(), f"no dask CLI beside {sys.executable}"
    deadline = time.monotonic() + 90
    sched_file = tmp_path / "scheduler.json"
    procs: list[subprocess.Popen] = []

    def dask(log, *args):  # output to tmp_path/<log>.log, to read when something fails
        with open(tmp_path / f"{log}.log", "wb") as out:
            procs.append(subprocess.Popen([str(DASK), *map(str, args)], stdout=out, stderr=subprocess.STDOUT,
                                          cwd=tmp_path, start_new_session=True))
        return procs[-1]

    try:
        dask("scheduler", "scheduler", "--host", "127.0.0.1", "--port", "0", "--no-dashboard",
             "--scheduler-file", sched_file, "--idle-timeout", "120s")
        _wait_for("the scheduler file", sched_file.exists, deadline, procs)
        address = json.loads(sched_file.read_text())["address"]
        assert address.startswith("tcp://127.0.0.1:"), address
        workers = [dask(f"w{i}", "worker", "--scheduler-file", sched_file, "--nworkers", "1", "--nthreads", "1",
                        "--host", "127.0.0.1", "--no-dashboard", "--name", f"w{i}",
                        "--local-directory", tmp_path / f"w{i}", "--death-timeout", "30")
                   for i in range(2)]
        yield address, procs[0], workers, _worker_pids(address, deadline)
    finally:
        _stop(procs[::-1])  # workers first, then the scheduler


def _temp_files(data: Path) -> list[Path]:
    """Every temporary file of a writer (``.<name>.<host>.<pid>.<uuid>.tmp``), dead or alive."""
    return sorted(data.rglob(".*.tmp"))


def _temp_pid(path: Path) -> int:
    return int(path.name.rsplit(".", 3)[1])


def _writer_pid(path: Path) -> int:
    return read_metadata(path)["provenance"]["pid"]


def _assert_same_bits(a: Path, b: Path) -> None:
    ta, tb = pq.read_table(a), pq.read_table(b)
    assert ta.column_names == tb.column_names, a.name
    assert ta.num_rows == tb.num_rows == ROWS, a.name
    for name in ta.column_names:
        x, y = ta.column(name), tb.column(name)
        assert x.type == y.type, (a.name, name)
        if name == "run_id":
            assert x.unique().to_pylist() == y.unique().to_pylist() == [a.stem], a.name
        else:  # bit patterns: -0.0 is not 0.0, a NaN equals itself
            xa, ya = x.to_numpy(), y.to_numpy()
            assert np.array_equal(xa.view(np.uint8), ya.view(np.uint8)), (a.name, name)


def test_a_worker_killed_mid_sweep_loses_nothing_and_changes_no_bit(tmp_path, cluster):
    deadline = time.monotonic() + DEADLINE_S
    address, (victim, _), pids = cluster
    assert sorted(pids) == ["w0", "w1"], pids
    cfg = tmp_path / "cluster.toml"
    cfg.write_text(CONFIG)
    runs = expand(load_config(cfg))
    expected = {r.run_id for r in runs}
    assert len(expected) == RUNS
    data, local = tmp_path / "data", tmp_path / "local"

    sweep = subprocess.Popen(cli("sweep", cfg, "--data", data, "--scheduler", address, "--chunk-size", "4"),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    writer: dict[Path, int] = {}  # run file -> pid of its writer, read once
    # the sweep's chunks (plan_chunks as run_sweep calls it: 2 workers, --chunk-size 4)
    chunk_of = {r.run_id: i for i, c in enumerate(plan_chunks(runs, str(data.resolve()), False, {}, 2, 4))
                for r in c.runs}

    def victim_mid_chunk() -> bool:
        """w0 wrote a few runs and is writing one of a chunk of which it wrote another, so it
        holds a half-written chunk (if the poll never sees that, it kills once w0 wrote 12)."""
        temps = []
        for folder in (data / "runs" / "model=4").glob("frequency=*"):  # one cheap pass: a write takes ~3 ms
            for f in os.scandir(folder):
                if f.name.endswith(".tmp") and not f.name.startswith(".."):  # not a sidecar's temp
                    temps.append(f.name)
                elif not f.name.startswith(".") and Path(f.path) not in writer:
                    writer[Path(f.path)] = _writer_pid(Path(f.path))
        wrote = [chunk_of[p.stem] for p, pid in writer.items() if pid == pids["w0"]]
        writing = {chunk_of[t[1:].split(".", 1)[0]] for t in temps if _temp_pid(Path(t)) == pids["w0"]}
        return len(wrote) >= 12 or (len(wrote) >= 4 and bool(writing.intersection(wrote)))

    try:
        _wait_for("w0 mid-chunk", victim_mid_chunk, deadline, [sweep, victim], poll=0.001)
        os.killpg(victim.pid, signal.SIGKILL)  # the nanny and its worker process: a machine gone
        n_at_kill = len(complete_ids(data))
        victim.wait(timeout=10)
        out, err = sweep.communicate(timeout=_left(deadline))
    finally:
        if sweep.poll() is None:
            os.killpg(sweep.pid, signal.SIGKILL)
            sweep.wait(timeout=10)
    assert n_at_kill <= RUNS - 20, n_at_kill  # the kill landed mid-sweep: work was left for w0
    assert sweep.returncode == 0 and "Traceback" not in err, (out, err)
    # runs w0 wrote before it died count as "already complete" when its chunk runs again
    m = re.search(r"sweep cluster: (\d+) runs: (\d+) computed, (\d+) already complete, 0 failed, 0 missing \(", out)
    assert m and int(m[1]) == int(m[2]) + int(m[3]) == RUNS, out
    assert f"dask {address} (2 workers)" in out, out

    # every run once, each written by one of the two workers; no failure records; no temporary
    # files but the one w0 was writing when it died, if the kill caught it mid-write (stale, so
    # the next sweep removes it)
    files = [p for p in (data / "runs").rglob("*.parquet") if not p.name.startswith(".")]
    assert sorted(p.stem for p in files) == sorted(expected)
    assert not (data / "failed").exists() or not any((data / "failed").iterdir())
    assert {_writer_pid(p) for p in files} == set(pids.values())
    assert {p: _writer_pid(p) for p in writer} == writer  # runs written before the kill were not written again
    temps = _temp_files(data)
    assert sorted(stale_temp_files(data)) == temps and {_temp_pid(t) for t in temps} <= {pids["w0"]}, temps
    again = subprocess.run(cli("sweep", cfg, "--data", data, "--scheduler", address), capture_output=True,
                           text=True, timeout=_left(deadline))
    assert again.returncode == 0 and f"0 computed, {RUNS} already complete, 0 failed, 0 missing" in again.stdout, again
    assert _temp_files(data) == []

    # the same bits as a local run of the same config, every column of every run
    r = subprocess.run(cli("sweep", cfg, "--data", local, "--jobs", "1"), capture_output=True, text=True,
                       timeout=_left(deadline))
    assert r.returncode == 0 and "in-process" in r.stdout, (r.stdout, r.stderr)
    local_files = complete_ids(local)
    assert set(local_files) == expected
    for run_id, path in complete_ids(data).items():
        _assert_same_bits(path, local_files[run_id])


LOST_CONFIG = """
[sweep]
name = "lost"
models = 4
frequencies = [20, 40, 60, 80, 100]
loads = {start = 0.0, stop = 40.0, step = 0.1}  # 2,000 runs: far more than run before the kill
duration = 0.2
[sweep.output]
traces = false
"""
#: what the sweep may take to end once its scheduler is gone: Dask's 10 s of reconnecting
#: (``Client(timeout="10s")``), then at most 30 s
LOST_BOUND_S = 40


@pytest.mark.parametrize("then", ["wait", "ctrl-c"])
def test_a_lost_scheduler_ends_the_sweep_in_one_line(tmp_path, cluster_and_scheduler, then):
    """The scheduler SIGKILLed mid-sweep: the sweep ends (exit 1) within Dask's reconnect time
    plus 30 s, with one line naming the address and saying a re-run resumes; or, Ctrl-C'd
    while Dask still tries to reconnect, exits 130 at once.  No traceback either way."""
    address, scheduler = cluster_and_scheduler
    cfg = tmp_path / "lost.toml"
    cfg.write_text(LOST_CONFIG)
    data = tmp_path / "data"
    sweep = subprocess.Popen(cli("sweep", cfg, "--data", data, "--scheduler", address, "--chunk-size", "5"),
                             stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        _wait_for("a few chunks written", lambda: len(list((data / "summary").glob("*.parquet"))) >= 3,
                  time.monotonic() + 60, [sweep], poll=0.01)
        os.killpg(scheduler.pid, signal.SIGKILL)
        killed = time.monotonic()
        if then == "ctrl-c":
            time.sleep(1.0)
            os.killpg(sweep.pid, signal.SIGINT)
        out, err = sweep.communicate(timeout=LOST_BOUND_S + 20)
        took = time.monotonic() - killed
    finally:
        if sweep.poll() is None:
            os.killpg(sweep.pid, signal.SIGKILL)
            sweep.wait(timeout=10)
    assert "Traceback" not in err, err
    if then == "ctrl-c":
        assert sweep.returncode == 130, (out, err)
        assert took < 1.0 + 10, took
        assert "run the same command again to resume" in err
    else:
        assert sweep.returncode == 1, (out, err)
        assert took < LOST_BOUND_S, took
        (line,) = [ln for ln in err.splitlines() if ln.strip()]
        assert line.startswith(f"error: lost the Dask scheduler {address}") and "to resume" in line, line
    m = re.search(r"(\d+) computed, 0 already complete, 0 failed, (\d+) missing", out)
    assert m and int(m[1]) >= 15 and int(m[1]) + int(m[2]) == 2000, out
    assert len(complete_ids(data)) == 0  # summaries only
