"""Executors: every backend is a concurrent.futures.Executor, driven by one sweep loop."""

from __future__ import annotations

import concurrent.futures as cf
import os
import threading
import time

import pytest

import musclepipe.pipeline.execute as execute
from musclepipe.pipeline import (
    complete_ids,
    config_from_dict,
    executors,
    expand,
    run_sweep,
)
from musclepipe.pipeline.chunks import run_chunk

SWEEP = {"sweep": {"name": "ex", "models": 4, "frequencies": [60, 100], "loads": [0.0, 1.0, 2.0], "duration": 0.05}}


class Progress:
    def __init__(self):
        self.calls = []

    def note(self, text):
        self.calls.append(("note", text))

    def start(self, total, done):
        self.calls.append(("start", total, done))

    def advance(self, ok, failed):
        self.calls.append(("advance", ok, failed))

    def stop(self):
        self.calls.append(("stop",))


def test_inline_executor_runs_at_submit_and_delivers_errors_through_the_future():
    ex = executors.InlineExecutor()
    assert isinstance(ex, cf.Executor)
    f = ex.submit(divmod, 7, 2)
    assert f.done() and f.result() == (3, 1)
    g = ex.submit(divmod, 1, 0)
    assert g.done() and isinstance(g.exception(), ZeroDivisionError)

    def interrupt():
        raise KeyboardInterrupt

    with pytest.raises(KeyboardInterrupt):  # Ctrl-C stops the loop, it is not a failed chunk
        ex.submit(interrupt)


def test_every_backend_is_a_concurrent_futures_executor():
    from distributed import LocalCluster

    backends = [executors.inline(), executors.process_pool(2)]
    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster:
        backends.append(executors.dask(cluster=cluster))
        for b in backends:
            assert isinstance(b.executor, cf.Executor), b.name
            assert b.executor.submit(pow, 2, 10).result(timeout=60) == 1024
            assert b.window >= b.workers >= 1
            b.close()
    assert [b.name.split()[0] for b in backends] == ["in-process", "process", "dask"]


def test_the_loop_keeps_at_most_window_chunks_in_flight_and_counts_every_run(tmp_path, monkeypatch):
    lock = threading.Lock()
    running = [0, 0]  # now, most

    def slow(chunk):
        with lock:
            running[0] += 1
            running[1] = max(running[1], running[0])
        time.sleep(0.02)
        with lock:
            running[0] -= 1
        return [{"run_id": r.run_id, "status": "failed", "error": "not run"} for r in chunk.runs]

    backend = executors.Backend(cf.ThreadPoolExecutor(max_workers=8), "threads", 2, 3)
    monkeypatch.setattr(executors, "process_pool", lambda workers: backend)
    monkeypatch.setattr(execute, "run_chunk", slow)
    cfg = config_from_dict(SWEEP)
    runs = expand(cfg)
    progress = Progress()
    s = run_sweep(cfg, runs, tmp_path / "data", jobs=2, chunk_size=1, progress=progress)
    assert s.executor == "threads" and len(s.failed) == len(runs) == 6
    assert running[1] == 3  # the window, though the thread pool would run 8 at once
    advances = [c for c in progress.calls if c[0] == "advance"]
    assert advances == [("advance", 0, 1)] * 6
    assert progress.calls[-1] == ("stop",) and ("start", 6, 0) in progress.calls


def _die(chunk):
    if any(r.load == 2.0 for r in chunk.runs):
        os._exit(3)  # as an OOM kill would: no exception, the worker is just gone
    return run_chunk(chunk)


def test_a_dead_pool_worker_loses_its_chunks_and_the_sweep_reports_them(tmp_path, monkeypatch):
    monkeypatch.setattr(execute, "run_chunk", _die)
    cfg = config_from_dict(SWEEP)
    runs = expand(cfg)
    s = run_sweep(cfg, runs, tmp_path / "data", jobs=2, chunk_size=1)
    assert not s.ok and s.errors and s.failed == []
    assert all(run is None and "runs lost: BrokenProcessPool" in err for run, err in s.errors)
    done = complete_ids(tmp_path / "data")
    assert s.missing == len(runs) - len(done) > 0
    assert not any(r.load == 2.0 for r in runs if r.run_id in done)


def test_ctrl_c_inside_an_inline_chunk_stops_the_sweep_with_what_was_done(tmp_path, monkeypatch):
    calls = []

    def interrupt_third(chunk):
        calls.append(chunk)
        if len(calls) == 3:
            raise KeyboardInterrupt
        return run_chunk(chunk)

    monkeypatch.setattr(execute, "run_chunk", interrupt_third)
    cfg = config_from_dict(SWEEP)
    runs = expand(cfg)
    s = run_sweep(cfg, runs, tmp_path / "data", jobs=1, chunk_size=1)
    assert s.interrupted and s.executor == "in-process" and len(calls) == 3
    assert s.computed == 2 and s.missing == 4 and len(complete_ids(tmp_path / "data")) == 2


def test_a_closed_scheduler_connection_is_not_logged_by_tornado():
    """The loss of a Dask scheduler is said in one line (lost_scheduler); tornado's callback logger
    must not add the executor futures' CommClosedError traceback, while other errors still show."""
    import logging

    from musclepipe.pipeline.executors import _ClosedComms

    class CommClosedError(OSError):
        pass

    def record(exc, msg="Exception in callback"):
        try:
            raise RuntimeError("gather failed") from exc
        except RuntimeError as wrapped:
            import sys

            return logging.LogRecord("tornado.application", logging.ERROR, __file__, 1, msg, (), sys.exc_info())

    f = _ClosedComms()
    assert f.filter(record(CommClosedError("in <TCP (closed)>: Stream is closed"))) is False
    assert f.filter(record(ValueError("a real error"))) is True
    assert f.filter(logging.LogRecord("x", logging.ERROR, __file__, 1, "CommClosedError: gone", (), None)) is False


def test_closed_connections_are_quiet_on_distributeds_own_handler():
    """distributed.batched logs "Batched Comm Closed" with the CommClosedError through the handler
    distributed configures on its "distributed" logger: that handler drops it too."""
    import logging
    import sys

    import distributed  # noqa: F401 - configures its logging

    from musclepipe.pipeline.executors import _quiet_closed_comms
    from distributed.comm.core import CommClosedError

    log = logging.getLogger("distributed")
    own = logging.StreamHandler()  # as distributed's logging config adds (not under every test runner)
    log.addHandler(own)
    try:
        _quiet_closed_comms()
        handlers = list(log.handlers)
    finally:
        log.removeHandler(own)
    assert own in handlers
    try:
        raise CommClosedError()
    except CommClosedError:
        rec = logging.LogRecord("distributed.batched", logging.INFO, __file__, 1, "Batched Comm Closed", (), sys.exc_info())
    assert all(h.filter(rec) is False for h in handlers)
    ok = logging.LogRecord("distributed.batched", logging.INFO, __file__, 1, "something else", (), None)
    assert all(h.filter(ok) for h in handlers)


def test_warm_up_imports_the_kernels_without_collecting_and_a_sweep_thaws_what_it_froze(tmp_path):
    """The sweep imports numba and the kernels' modules with the cyclic collector paused and
    freezes what the process then holds (gc.freeze, so neither it nor a forked worker traverses
    that again): a handful of collections instead of ~250.  What was frozen, garbage included,
    is thawed and collectable again once the sweep's workers are gone; a second load freezes
    nothing.  In a fresh interpreter (the modules not yet imported)."""
    import subprocess
    import sys

    code = """
import gc, sys, weakref
seen = []
gc.callbacks.append(lambda phase, info: seen.append(phase) if phase == "start" else None)
class Cycle: pass
from musclepipe.pipeline.chunks import warm_up
assert "numba" not in sys.modules
gc.disable(); c = Cycle(); c.me = c; ref = weakref.ref(c); del c; gc.enable()  # garbage, not yet collected
before = len(seen)
thaw = warm_up([4])
during, frozen = len(seen) - before, gc.get_freeze_count()
gc.collect()
kept = ref() is not None  # frozen with the rest
thaw()
gc.collect()
print(during, frozen, kept, ref() is None, gc.get_freeze_count(), gc.isenabled())
again = warm_up([4])
print(again is not thaw, gc.get_freeze_count())
"""
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    first, second = r.stdout.split("\n")[:2]
    during, frozen, kept, collected, left, enabled = first.split()
    assert int(during) < 30, r.stdout  # ~250 with the collector running while numba is imported
    assert int(frozen) > 50_000 and kept == "True" and collected == "True" and left == "0", r.stdout
    assert enabled == "True" and second == "True 0", r.stdout
    # a sweep in a fresh process: frozen when its pool forks, thawed when the pool is gone
    sweep = f"""
import gc
from musclepipe.pipeline import config_from_dict, executors, run_sweep
at_fork, process_pool = [], executors.process_pool
def pool(n):
    at_fork.append(gc.get_freeze_count())
    return process_pool(n)
executors.process_pool = pool  # what the sweep calls to fork its workers
cfg = config_from_dict({{"sweep": {{"name": "t", "models": 4, "frequencies": 100, "loads": [0.0, 1.0], "duration": 0.02}}}})
s = run_sweep(cfg, None, {str(tmp_path / "d")!r}, jobs=2)
print(s.computed, at_fork[0] > 50_000, gc.get_freeze_count())
"""
    r = subprocess.run([sys.executable, "-c", sweep], capture_output=True, text=True, check=True)
    assert r.stdout.split() == ["2", "True", "0"], r.stdout + r.stderr
