"""Running a sweep: the missing runs, in chunks (:mod:`.chunks`), on an executor (:mod:`.executors`).

One loop serves every executor: it keeps at most ``backend.window`` chunks in flight through
``Executor.submit``, and counts each chunk's outcomes as its future completes.

* **Failures.**  A run that fails is recorded by the worker (``DIR/failed/<run_id>.json``) and
  the sweep goes on; a chunk whose worker died (OOM kill, a lost Dask worker) is reported as
  lost runs, which the next sweep computes.
* **Interrupts.**  Ctrl-C / SIGTERM: nothing more is submitted, queued chunks are cancelled,
  running ones finish (each is well under a second), and the summary says what is missing.
  SIGKILL: nothing to do, every file is atomic; pool workers get SIGKILL with their parent.
"""

from __future__ import annotations

import concurrent.futures as cf
import os
import signal
import time
from dataclasses import dataclass, field
from pathlib import Path

from musclepipe.errors import InputError
from musclepipe.pipeline import executors
from musclepipe.pipeline.chunks import (  # noqa: F401 - _end, _phase, warm_up: for benchmarks/
    Chunk,
    _end,
    _phase,
    now_iso,
    plan_chunks,
    run_chunk,
    warm_up,
)
from musclepipe.pipeline.config import SweepConfig
from musclepipe.pipeline.expand import Run
from musclepipe.pipeline.provenance import provenance
from musclepipe.pipeline.store import remove_stale_temp_files, write_manifest
from musclepipe.pipeline.summaries import complete_runs, drop_rewritten, summarised_ids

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
    quarantined: list = field(default_factory=list)  # damaged files moved aside before the sweep

    @property
    def ok(self) -> bool:
        return not (self.failed or self.errors or self.missing or self.interrupted)


def _drive(backend: executors.Backend, chunks: list[Chunk], in_flight: dict, count) -> None:
    """The sweep loop: submit chunks (at most ``backend.window`` in flight, in ``in_flight``)
    and ``count(chunk, outcomes, error)`` each as it completes."""
    queue = iter(chunks)

    def top_up():
        while len(in_flight) < backend.window:
            chunk = next(queue, None)
            if chunk is None:
                return
            try:
                in_flight[backend.executor.submit(run_chunk, chunk)] = chunk
            except RuntimeError as exc:  # a broken pool (a worker was killed) takes no more work
                count(chunk, None, f"{type(exc).__name__}: {exc}")

    top_up()
    while in_flight:
        finished, _ = cf.wait(in_flight, return_when=cf.FIRST_COMPLETED)
        for f in finished:
            chunk = in_flight.pop(f)
            try:
                outcomes = f.result()
            except Exception as exc:  # noqa: BLE001 - a worker died (OOM kill, KilledWorker, ...)
                count(chunk, None, f"{type(exc).__name__}: {exc}")
            else:
                count(chunk, outcomes, None)
        top_up()


@dataclass
class _Counter:
    """Adds each chunk's outcomes to the summary and advances the progress bar."""

    summary: Summary
    by_id: dict
    progress: object = None

    def __call__(self, chunk: Chunk, outcomes: list[dict] | None, error: str | None) -> None:
        s = self.summary
        ok = bad = 0
        if error is not None:
            s.errors.append((None, f"{len(chunk.runs)} runs lost: {error}"))
        for o in outcomes or ():
            st = o["status"]
            if st == "ok":
                s.computed += 1
                s.simulate_s += o["simulate_s"]
                s.write_s += o["write_s"]
                s.bytes += o["bytes"]
                ok += 1
            elif st == "cached":
                s.cached += 1
                ok += 1
            elif st == "failed":
                s.failed.append((self.by_id[o["run_id"]], o["error"]))
                bad += 1
            else:
                s.errors.append((self.by_id[o["run_id"]], o["error"]))
                bad += 1
        if self.progress is not None:
            self.progress.advance(ok, bad)


def _raise_interrupt(signum, frame):  # SIGTERM -> the same clean stop as Ctrl-C
    raise KeyboardInterrupt


def run_sweep(config: SweepConfig, runs: list[Run], data_dir: str | os.PathLike, *, jobs: int | None = None,
              force: bool = False, scheduler: str | None = None, dask_local: int | None = None,
              dask_cluster=None, chunk_size: int | None = None, progress=None, heal: bool = True) -> Summary:
    """Run what is missing of ``runs`` into ``data_dir``; return a :class:`Summary`.

    ``heal``: first move damaged files to the quarantine (:func:`musclepipe.pipeline.integrity.heal`,
    the cheap check), so that this sweep recomputes their runs; they are listed in
    ``Summary.quarantined``.  The CLI heals (and reports) before it calls this.

    ``progress`` is an object with ``start(total, done)``, ``advance(ok, failed)`` and
    ``stop()`` (see :mod:`.progress`), or None."""
    t_start = time.perf_counter()
    data = Path(data_dir).resolve()
    summary = Summary(config.name, len(runs))
    if data.exists() and not data.is_dir():
        raise InputError(f"--data {str(data_dir)!r} is not a directory")
    if heal and data.is_dir():
        from musclepipe.pipeline.integrity import heal as _heal

        summary.quarantined = [str(p.path) for p in _heal(data)]
    summarised = summarised_ids(data)
    done = complete_runs(data, runs, summarised)
    todo = runs if force else [r for r in runs if r.run_id not in done]
    backend = None
    old_term = None
    in_flight: dict = {}  # future -> chunk
    try:
        if todo and (dask_cluster is not None or scheduler is not None or dask_local is not None):
            backend = executors.dask(scheduler, dask_local, dask_cluster)  # before anything is written
        try:
            (data / ("runs" if any(r.output.traces for r in runs) else "summary")).mkdir(parents=True, exist_ok=True)
            summary.manifest = str(write_manifest(data, config, runs, now_iso()))
            remove_stale_temp_files(data)
        except OSError as exc:
            raise InputError(f"cannot write to the data directory {str(data_dir)!r}: {exc.strerror or exc}") from None
        summary.cached = len(runs) - len(todo)
        if not todo:
            summary.wall_s = time.perf_counter() - t_start
            return summary
        if hasattr(signal, "SIGTERM") and executors.in_main_thread():
            old_term = signal.signal(signal.SIGTERM, _raise_interrupt)
        workers = backend.workers if backend is not None else min(max(1, jobs or _cpu_count()), len(todo))
        chunks = plan_chunks(todo, str(data), force, {}, workers, chunk_size)
        if backend is None:
            if progress is not None:
                progress.note("loading the model kernels (a first use compiles them: ~10 s a model)")
            warm_up({r.model for r in todo})  # forked workers inherit the loaded kernels
            workers = min(workers, len(chunks))
            backend = executors.inline() if workers == 1 else executors.process_pool(workers)
        summary.executor = backend.name
        context = {
            "sweep": {"name": config.name, "config": None if config.path is None else str(Path(config.path).resolve()),
                      "config_sha256": config.source_sha256, "overrides": list(config.overrides)},
            "provenance": provenance(backend.name),
        }
        # rows already written are not written again (a traced sweep over summarised runs)
        if force:
            summarised = drop_rewritten(data, {r.run_id for r in todo})
        chunks = [Chunk(c.data_dir, c.runs, c.force, context, frozenset(r.run_id for r in c.runs) & summarised)
                  for c in chunks]
        count = _Counter(summary, {r.run_id: r for r in todo}, progress)
        if progress is not None:
            progress.start(len(runs), summary.cached)
        try:
            _drive(backend, chunks, in_flight, count)
        except KeyboardInterrupt:
            summary.interrupted = True
            if progress is not None:
                progress.note("interrupted: finishing running chunks")
            for f in in_flight:
                f.cancel()
    except KeyboardInterrupt:
        summary.interrupted = True
    finally:
        if progress is not None:
            progress.stop()
        if backend is not None:
            try:
                backend.close()
            except KeyboardInterrupt:
                summary.interrupted = True
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)
    done = complete_runs(data, runs)
    if not force:  # chunks that finished while an interrupt was being handled count too
        summary.computed = max(summary.computed, sum(r.run_id in done for r in runs) - summary.cached)
    failed_ids = {r.run_id for r, _ in summary.failed}
    summary.missing = sum(1 for r in runs if r.run_id not in done and r.run_id not in failed_ids)
    summary.wall_s = time.perf_counter() - t_start
    return summary


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


__all__ = ["run_sweep", "run_chunk", "plan_chunks", "Chunk", "Summary", "warm_up"]
