"""Running a sweep: runs grouped into chunks for ``simulate_batch``, on an executor.

* **Chunks.**  Runs of one model that share everything the kernel call shares (duration,
  protocol, RK4 substeps, fine-step window, sample period, output options) go to
  :func:`musclepipe.simulate_batch` together, at most ``MAX_CHUNK_SAMPLES`` samples at a time.
  The substeps are passed explicitly, so every run's numbers are those of ``simulate()`` for
  that run alone, whatever it is batched with: the same bits on every executor.
* **Executors.**  In-process (one worker), a local process pool (``--jobs``; forked after the
  kernels are loaded, so workers start warm), or Dask distributed (``--scheduler`` for an
  existing cluster, ``--dask-local N`` for a loopback ``LocalCluster``).  Workers write the
  files themselves (on Dask the data directory must be visible to every worker at the same
  absolute path) and return a few numbers per run.
* **Failures.**  A run that diverges, or that ``simulate_batch`` rejects as a combination (an
  :class:`~musclepipe.errors.InputError` for one run of a chunk: the chunk is then retried run by
  run), is recorded in ``DIR/failed/<run_id>.json`` and the sweep goes on.
* **Interrupts.**  Ctrl-C / SIGTERM: pending chunks are cancelled, running ones finish (each is
  well under a second), and the summary says what is missing.  SIGKILL: nothing to do, every
  file is atomic; pool workers get SIGKILL with their parent (Linux ``PR_SET_PDEATHSIG``).
"""

from __future__ import annotations

import concurrent.futures as cf
import math
import multiprocessing
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from musclepipe.errors import InputError
from musclepipe.pipeline.config import Output, SweepConfig
from musclepipe.pipeline.expand import Run
from musclepipe.pipeline.provenance import provenance
from musclepipe.pipeline.store import (
    HOST,
    complete_ids,
    failure_path,
    remove_stale_temp_files,
    run_path,
    run_table,
    write_json_atomic,
    write_manifest,
    write_table_atomic,
)

#: most samples (runs x samples per run) in one kernel call: ~0.5 GB of output at most
MAX_CHUNK_SAMPLES = 200_000
MAX_CHUNK_RUNS = 16


def now_iso(t: float | None = None) -> str:
    return datetime.fromtimestamp(time.time() if t is None else t, timezone.utc).isoformat(timespec="milliseconds")


# ----------------------------------------------------------------------------- provenance


# ----------------------------------------------------------------------------- chunks


@dataclass(frozen=True)
class Chunk:
    data_dir: str
    runs: tuple[Run, ...]
    force: bool
    context: dict = field(compare=False)  # {"sweep": {...}, "provenance": {...}}

    @property
    def first(self) -> Run:
        return self.runs[0]


def n_samples(run: Run) -> int:
    return int(math.floor(run.duration / run.filter_period + 1e-9)) + 1


def plan_chunks(runs: list[Run], data_dir: str, force: bool, context: dict, workers: int,
                chunk_size: int | None = None) -> list[Chunk]:
    """Group runs that may share a kernel call; cut groups into chunks; longest first."""
    groups: dict[tuple, list[Run]] = {}
    for r in runs:
        groups.setdefault(r.group_key(), []).append(r)
    auto = max(1, math.ceil(len(runs) / (4 * max(1, workers))))  # >= 4 chunks per worker
    chunks = []
    for group in groups.values():
        cap = max(1, MAX_CHUNK_SAMPLES // n_samples(group[0]))
        size = max(1, min(chunk_size or min(auto, MAX_CHUNK_RUNS), cap))
        for i in range(0, len(group), size):
            chunks.append(Chunk(data_dir, tuple(group[i:i + size]), force, context))
    chunks.sort(key=lambda c: -len(c.runs) * n_samples(c.first))
    return chunks


def _simulate(runs: list[Run]):
    """simulate_batch over runs of one group -> [(run, frame, error)], and seconds spent.

    If the batch call rejects its input (InputError, or anything unexpected), each run is tried
    alone, so one bad combination fails one run, not its chunk."""
    from musclepipe.numerics.solve import simulate_batch

    first = runs[0]
    cols = first.output.columns  # the kernel then computes and keeps only these
    kw = dict(twitch=first.twitch, end=_end(first.end), reflex_phase=_phase(first.reflex_phase),
              substeps=first.substeps, columns=None if cols is None else [c for c in cols if c != "time_s"])

    def call(rs):
        from musclepipe.numerics.solve import RunSpec

        specs = [RunSpec(r.frequency, r.load, dict(r.overrides)) for r in rs]
        return simulate_batch(first.model, specs, first.duration, **kw)

    t0 = time.perf_counter()
    try:
        res = call(runs)
        return [(r, b.frame, _clean(b.error)) for r, b in zip(runs, res)], time.perf_counter() - t0
    except Exception:  # noqa: BLE001 - isolate the culprit below
        pass
    out = []
    for r in runs:
        try:
            b = call([r])[0]
            out.append((r, b.frame, _clean(b.error)))
        except InputError as exc:
            out.append((r, None, f"invalid run: {exc}"))
        except Exception as exc:  # noqa: BLE001 - recorded, the sweep goes on
            out.append((r, None, f"{type(exc).__name__}: {exc}"))
    return out, time.perf_counter() - t0


def _clean(error: str | None) -> str | None:
    """The core's messages end with "nothing was written" (true for `musclepipe run`); in a sweep
    the failure is written, to DIR/failed/."""
    return None if error is None else error.removesuffix("; nothing was written")


def _end(name: str):
    from musclepipe.model.catalogue import End

    return End[name.upper()]


def _phase(name: str):
    from musclepipe.model.protocols import ReflexPhase

    return ReflexPhase[name.upper()]


def run_chunk(chunk: Chunk) -> list[dict]:
    """Simulate and write the runs of one chunk (skipping those already complete unless
    ``force``).  Returns one small dict per run: run_id, status (ok / failed / cached / error),
    error, simulate_s, write_s, bytes."""
    data = Path(chunk.data_dir)
    outcomes, todo = [], []
    for r in chunk.runs:
        if not chunk.force and run_path(data, r).exists():  # another sweep may have done it
            outcomes.append({"run_id": r.run_id, "status": "cached"})
        else:
            todo.append(r)
    if not todo:
        return outcomes
    started = time.time()
    results, sim_s = _simulate(todo)
    share = sim_s / len(todo)
    prov = dict(chunk.context.get("provenance", {}))
    prov.update(host=HOST, pid=os.getpid(), batch_size=len(todo), batch_simulate_s=round(sim_s, 6),
                started=now_iso(started))
    for r, frame, error in results:
        t0 = time.perf_counter()
        sweep_info = dict(chunk.context.get("sweep", {}), grids=list(r.grids), labels=list(r.labels))
        try:
            if frame is not None:
                meta = dict(frame.attrs.get("musclepipe", {}))
                frame.attrs = {}  # pandas deep-copies attrs on every column access (3 ms a run)
                p = dict(prov, finished=now_iso(), wall_s=round(share + time.perf_counter() - t0, 6),
                         simulate_s=round(share, 6))
                meta.update(run_id=r.run_id, run=r.config, output=r.output.canonical(), sweep=sweep_info,
                            provenance=p)
                nbytes = write_table_atomic(run_path(data, r), run_table(frame, r, meta))
                fp = failure_path(data, r.run_id)
                if fp.exists():
                    fp.unlink(missing_ok=True)
                outcomes.append({"run_id": r.run_id, "status": "ok", "simulate_s": share,
                                 "write_s": time.perf_counter() - t0, "bytes": nbytes})
            else:
                write_json_atomic(failure_path(data, r.run_id), {
                    "run_id": r.run_id, "error": error, "describe": r.describe(), "run": r.config,
                    "sweep": sweep_info, "provenance": dict(prov, finished=now_iso()),
                })
                outcomes.append({"run_id": r.run_id, "status": "failed", "error": error, "simulate_s": share,
                                 "write_s": time.perf_counter() - t0})
        except OSError as exc:
            outcomes.append({"run_id": r.run_id, "status": "error",
                             "error": f"cannot write {r.relpath}: {exc.strerror or exc}"})
        del frame
    return outcomes


def warm_up(models) -> None:
    """Load (or compile) the kernel of each model in this process: forked workers inherit it."""
    from musclepipe.numerics.warmup import compile_model

    for m in sorted(set(models)):
        compile_model(m)


# ----------------------------------------------------------------------------- executors


def _worker_init() -> None:
    # the parent handles Ctrl-C and SIGTERM (also when sent to the whole process group) and
    # stops the pool cleanly; if the parent dies, PR_SET_PDEATHSIG below kills us
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    signal.signal(signal.SIGTERM, signal.SIG_IGN)
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL("libc.so.6", use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):
            pass


class _Serial:
    name = "in-process"

    def __init__(self):
        self._pending: list[Chunk] = []

    def submit_all(self, chunks):
        self._pending = list(chunks)

    def results(self):
        while self._pending:
            c = self._pending.pop(0)
            yield c, run_chunk(c), None

    def cancel(self):
        self._pending = []

    def close(self):
        pass


class _Pool:
    def __init__(self, workers: int):
        ctx = multiprocessing.get_context("fork" if sys.platform.startswith("linux") else "spawn")
        self.name = f"process pool ({workers} workers)"
        self.ex = cf.ProcessPoolExecutor(max_workers=workers, mp_context=ctx, initializer=_worker_init)
        self.futs: dict = {}

    def submit_all(self, chunks):
        self.futs = {self.ex.submit(run_chunk, c): c for c in chunks}

    def results(self):
        for f in cf.as_completed(self.futs):
            c = self.futs[f]
            try:
                yield c, f.result(), None
            except Exception as exc:  # noqa: BLE001 - a worker died (OOM kill, ...)
                yield c, None, f"{type(exc).__name__}: {exc}"

    def cancel(self):
        for f in self.futs:
            f.cancel()
        self.ex.shutdown(wait=True, cancel_futures=True)

    def close(self):
        self.ex.shutdown(wait=True, cancel_futures=True)


def _probe(address: str) -> None:
    """Fail fast (one line) when nothing listens at a tcp:// scheduler address."""
    import socket
    from urllib.parse import urlsplit

    u = urlsplit(address)
    if u.scheme not in ("tcp", "tls", "ws", "wss") or not u.hostname or not u.port:
        if u.scheme in ("tcp", "tls"):
            raise InputError(f"--scheduler {address!r} is not an address like tcp://127.0.0.1:8786")
        return  # another transport: let distributed try
    try:
        socket.create_connection((u.hostname, u.port), timeout=10).close()
    except OSError as exc:
        raise InputError(f"cannot connect to the Dask scheduler {address}: {exc.strerror or exc}") from None


class _Dask:
    def __init__(self, scheduler: str | None = None, local_workers: int | None = None, cluster=None):
        try:
            import logging

            from distributed import Client, LocalCluster
        except ImportError:
            raise InputError("Dask needs dask[distributed]: pip install 'dask[distributed]>=2024.1'") from None
        self.cluster = None
        if cluster is not None:
            self.client = Client(cluster)
        elif scheduler is not None:
            _probe(scheduler)
            try:
                self.client = Client(scheduler, timeout="10s")
            except (OSError, TimeoutError) as exc:
                raise InputError(f"cannot connect to the Dask scheduler {scheduler}: {exc}") from None
        else:
            # workers started while SIGINT is ignored keep ignoring it (CPython installs its
            # KeyboardInterrupt handler only when SIGINT is not ignored at start): Ctrl-C reaches
            # only this process, which then cancels the tasks and closes the cluster cleanly
            old = signal.signal(signal.SIGINT, signal.SIG_IGN) if _in_main_thread() else None
            try:
                self.cluster = LocalCluster(n_workers=local_workers, threads_per_worker=1, processes=True,
                                            host="127.0.0.1", dashboard_address=None, silence_logs=logging.ERROR)
            finally:
                if old is not None:
                    signal.signal(signal.SIGINT, old)
            self.client = Client(self.cluster)
        try:
            self.client.wait_for_workers(1, timeout=60)
        except (OSError, TimeoutError) as exc:
            self.close()
            raise InputError(f"no Dask workers at {self.client.scheduler.address}: {exc}") from None
        n = len(self.client.nthreads())
        self.workers = max(1, n)
        self.name = f"dask {self.client.scheduler.address} ({n} workers)"
        self.futs: list = []

    def submit_all(self, chunks):
        self.chunks = list(chunks)
        self.futs = self.client.map(run_chunk, self.chunks, pure=False)
        self.by_key = {f.key: c for f, c in zip(self.futs, self.chunks)}

    def results(self):
        from distributed import as_completed

        for f in as_completed(self.futs):
            c = self.by_key[f.key]
            try:
                yield c, f.result(), None
            except Exception as exc:  # noqa: BLE001 - KilledWorker, ...
                yield c, None, f"{type(exc).__name__}: {exc}"

    def cancel(self):
        if self.futs:
            self.client.cancel(self.futs)

    def close(self):
        try:
            self.client.close()
        finally:
            if self.cluster is not None:
                self.cluster.close()


# ----------------------------------------------------------------------------- the sweep


@dataclass
class Summary:
    name: str
    total: int
    cached: int = 0
    computed: int = 0
    failed: list = field(default_factory=list)  # (run, error)
    errors: list = field(default_factory=list)  # (run or None, message): not recorded
    missing: int = 0
    interrupted: bool = False
    wall_s: float = 0.0
    simulate_s: float = 0.0
    write_s: float = 0.0
    bytes: int = 0
    executor: str = ""
    manifest: str = ""

    @property
    def ok(self) -> bool:
        return not (self.failed or self.errors or self.missing or self.interrupted)


def _raise_interrupt(signum, frame):  # SIGTERM -> the same clean stop as Ctrl-C
    raise KeyboardInterrupt


def run_sweep(config: SweepConfig, runs: list[Run], data_dir: str | os.PathLike, *, jobs: int | None = None,
              force: bool = False, scheduler: str | None = None, dask_local: int | None = None,
              dask_cluster=None, chunk_size: int | None = None, progress=None) -> Summary:
    """Run what is missing of ``runs`` into ``data_dir``; return a :class:`Summary`.

    ``progress`` is an object with ``start(total, done)``, ``advance(ok, failed)`` and
    ``stop()`` (see :mod:`.progress`), or None."""
    t_start = time.perf_counter()
    data = Path(data_dir).resolve()
    summary = Summary(config.name, len(runs))
    if data.exists() and not data.is_dir():
        raise InputError(f"--data {str(data_dir)!r} is not a directory")
    done = complete_ids(data)
    todo = runs if force else [r for r in runs if r.run_id not in done]
    executor = None
    old_term = None
    try:
        if todo and (dask_cluster is not None or scheduler is not None or dask_local is not None):
            executor = _Dask(scheduler, dask_local, dask_cluster)  # before anything is written
        try:
            (data / "runs").mkdir(parents=True, exist_ok=True)
            summary.manifest = str(write_manifest(data, config, runs, now_iso()))
            remove_stale_temp_files(data)
        except OSError as exc:
            raise InputError(f"cannot write to the data directory {str(data_dir)!r}: {exc.strerror or exc}") from None
        summary.cached = len(runs) - len(todo)
        if not todo:
            summary.wall_s = time.perf_counter() - t_start
            return summary
        if hasattr(signal, "SIGTERM") and _in_main_thread():
            old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
        workers = executor.workers if executor is not None else min(max(1, jobs or _cpu_count()), len(todo))
        chunks = plan_chunks(todo, str(data), force, {}, workers, chunk_size)
        if executor is None:
            workers = min(workers, len(chunks))
            executor = _Serial() if workers == 1 else _Pool(workers)
            if progress is not None:
                progress.note("loading the model kernels (a first use compiles them: ~10 s a model)")
            warm_up({r.model for r in todo})  # forked workers inherit the loaded kernels
        summary.executor = executor.name
        context = {
            "sweep": {"name": config.name, "config": None if config.path is None else str(Path(config.path).resolve()),
                      "config_sha256": config.source_sha256, "overrides": list(config.overrides)},
            "provenance": provenance(executor.name),
        }
        chunks = [Chunk(c.data_dir, c.runs, c.force, context) for c in chunks]
        by_id = {r.run_id: r for r in todo}
        if progress is not None:
            progress.start(len(runs), summary.cached)
        executor.submit_all(chunks)
        try:
            for chunk, outcomes, err in executor.results():
                if err is not None:
                    summary.errors.append((None, f"{len(chunk.runs)} runs lost: {err}"))
                    if progress is not None:
                        progress.advance(0, 0)
                    continue
                ok = bad = 0
                for o in outcomes:
                    st = o["status"]
                    if st == "ok":
                        summary.computed += 1
                        summary.simulate_s += o["simulate_s"]
                        summary.write_s += o["write_s"]
                        summary.bytes += o["bytes"]
                        ok += 1
                    elif st == "cached":
                        summary.cached += 1
                        ok += 1
                    elif st == "failed":
                        summary.failed.append((by_id[o["run_id"]], o["error"]))
                        bad += 1
                    else:
                        summary.errors.append((by_id[o["run_id"]], o["error"]))
                        bad += 1
                if progress is not None:
                    progress.advance(ok, bad)
        except KeyboardInterrupt:
            summary.interrupted = True
            if progress is not None:
                progress.note("interrupted: finishing running chunks")
            executor.cancel()
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        if progress is not None:
            progress.stop()
        if executor is not None:
            try:
                executor.close()
            except KeyboardInterrupt:
                summary.interrupted = True
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    done = complete_ids(data)
    if not force:  # chunks that finished while an interrupt was being handled count too
        summary.computed = max(summary.computed, sum(r.run_id in done for r in runs) - summary.cached)
    failed_ids = {r.run_id for r, _ in summary.failed}
    summary.missing = sum(1 for r in runs if r.run_id not in done and r.run_id not in failed_ids)
    summary.wall_s = time.perf_counter() - t_start
    return summary


def _in_main_thread() -> bool:
    import threading

    return threading.current_thread() is threading.main_thread()


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


__all__ = ["run_sweep", "run_chunk", "plan_chunks", "Chunk", "Summary", "warm_up", "provenance", "Output"]
