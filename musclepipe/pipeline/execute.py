"""Running a sweep: the missing runs, in chunks (:mod:`.chunks`), on an executor (:mod:`.executors`).

One loop serves every executor: it keeps at most ``backend.window`` chunks in flight through
``Executor.submit``, and counts each chunk's outcomes as its future completes.

* **Failures.**  A run that fails is recorded by the worker (``DIR/failed/<run_id>.json``) and
  the sweep goes on; a chunk whose worker died (OOM kill, a lost Dask worker) is reported as
  lost runs, which the next sweep computes.
* **Interrupts.**  Ctrl-C / SIGTERM, any number, at any moment (:mod:`.interrupts`): a signal
  only sets a flag, which the loop reads between waits of :data:`POLL_S`, so no
  ``KeyboardInterrupt`` lands inside the pool's own locks.  After the first, nothing more is
  submitted, queued chunks are cancelled, running ones may finish for :data:`GRACE_S`; then,
  or at once on a second signal, the pool's workers are killed (every file is atomic: a killed
  writer leaves a temporary file, removed here once it is dead).  The summary counts the runs
  that are complete on disk.  SIGKILL: nothing to do; pool workers get SIGKILL with their parent.
"""

from __future__ import annotations

import concurrent.futures as cf
import contextlib
import os
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from musclepipe.errors import InputError
from musclepipe.pipeline import executors, locks
from musclepipe.pipeline.chunks import (  # noqa: F401 - _end, _phase, warm_up, plan_chunks: for benchmarks/
    Chunk,
    _end,
    _phase,
    chunk_sizer,
    count_chunks,
    now_iso,
    plan_chunks,
    run_chunk,
    stream_chunks,
    summary_chunk_runs,
    warm_up,
)
from musclepipe.pipeline.config import SweepConfig
from musclepipe.pipeline.expand import Run
from musclepipe.pipeline.interrupts import StopRequest
from musclepipe.pipeline.sweep_options import SweepOptions
from musclepipe.pipeline.provenance import provenance_in_background
from musclepipe.pipeline.plan import (  # noqa: F401 - survey, Survey: the sweep's parts, for callers
    Plan,
    Survey,
    as_plan,
    complete_u64,
    ids_u64,
    isin_sorted,
    survey,
    todo_blocks,
)
from musclepipe.pipeline.store import remove_stale_temp_files
from musclepipe.pipeline.summaries import drop_rewritten_u64, summary_files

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
    lost: str = ""  # why the executor stopped mid-sweep (a lost Dask scheduler), or ""
    counted: bool = True  # False: stopped before its runs were surveyed (cached, missing unknown)

    @property
    def ok(self) -> bool:
        return not (self.failed or self.errors or self.missing or self.interrupted or self.lost)


#: seconds that running chunks may take to finish after the first signal (a second one, or
#: the end of the grace, kills the pool's workers): long enough for a thesis chunk (~0.1-1 s)
GRACE_S = 2.0
#: seconds between two looks at the stop flag while chunks run
POLL_S = 0.05


def _drive(backend: executors.Backend, chunks: list[Chunk], in_flight: dict, count, stop: StopRequest) -> None:
    """The sweep loop: submit chunks (at most ``backend.window`` in flight, in ``in_flight``)
    and ``count(chunk, outcomes, error)`` each as it completes, until done or ``stop``."""
    queue = iter(chunks)
    # a chunk computed here may be cut short by the first signal; a pool's submit never is
    guard = stop.raising if backend.in_process else contextlib.nullcontext

    def top_up():
        while len(in_flight) < backend.window and not stop.requested:
            chunk = next(queue, None)
            if chunk is None:
                return
            try:
                with guard():
                    in_flight[backend.executor.submit(run_chunk, chunk)] = chunk
            except RuntimeError as exc:  # a broken pool (a worker was killed) takes no more work
                count(chunk, None, f"{type(exc).__name__}: {exc}")

    top_up()
    while in_flight and not stop.requested:
        finished, _ = cf.wait(in_flight, timeout=POLL_S, return_when=cf.FIRST_COMPLETED)
        _collect(finished, in_flight, count)
        why = backend.lost() if backend.lost is not None else None
        if why is not None:
            raise BackendLost(why)
        top_up()


class BackendLost(Exception):
    """The executor can run nothing more (:attr:`executors.Backend.lost`): the sweep ends, and
    what was written stays for the next one."""


def _collect(finished, in_flight: dict, count) -> None:
    for f in finished:
        chunk = in_flight.pop(f)
        if f.cancelled():
            continue
        try:
            outcomes = f.result()
        except Exception as exc:  # noqa: BLE001 - a worker died (OOM kill, KilledWorker, ...)
            count(chunk, None, f"{type(exc).__name__}: {exc}")
        else:
            count(chunk, outcomes, None)


def _wind_down(backend: executors.Backend, in_flight: dict, count, stop: StopRequest) -> None:
    """After a stop request: let the chunks in flight finish until ``GRACE_S`` after the first
    signal or a second signal, then kill the workers (a pool's workers ignore signals; a chunk
    with absurd substeps could run for minutes).  Only a backend that cannot be killed (Dask)
    has its queued chunks cancelled: a local pool fails its pending futures when its workers
    die, and Python 3.11's pool then raises InvalidStateError in its own thread (a traceback)
    for one that was cancelled; its queue holds at most ``window`` chunks anyway."""
    if backend.killer is None:
        for f in in_flight:
            f.cancel()
    deadline = (stop.first_at or time.monotonic()) + GRACE_S
    while in_flight and not stop.hurry and time.monotonic() < deadline:
        finished, _ = cf.wait(in_flight, timeout=POLL_S, return_when=cf.FIRST_COMPLETED)
        _collect(finished, in_flight, count)
        if backend.lost is not None and backend.lost() is not None:
            break  # nothing in flight can finish now
    backend.kill()


@dataclass
class _Counter:
    """Adds each chunk's outcomes to the summary and advances the progress bar."""

    summary: Summary
    progress: object = None

    def __call__(self, chunk: Chunk, outcomes: list[dict] | None, error: str | None) -> None:
        s = self.summary
        ok = bad = 0
        if error is not None:
            s.errors.append((None, f"{len(chunk.runs)} runs lost: {error}"))
        by_id = None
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
            else:
                by_id = by_id or {r.run_id: r for r in chunk.runs}
                (s.failed if st == "failed" else s.errors).append((by_id[o["run_id"]], o["error"]))
                bad += 1
        if self.progress is not None:
            self.progress.advance(ok, bad)


def run_sweep(config: SweepConfig, runs: list[Run] | Plan | None, data_dir: str | os.PathLike, *,
              jobs: int | None = None, force: bool = False, scheduler: str | None = None,
              dask_local: int | None = None, dask_cluster=None, chunk_size: int | None = None, progress=None,
              heal: bool = True, stop: StopRequest | None = None, max_runs: int | None = None,
              options: SweepOptions | None = None) -> Summary:
    """Run what is missing of ``runs`` into ``data_dir``; return a :class:`Summary`.

    ``runs``: a list (``expand(config)``, ``point_runs``), or None for the config's own runs,
    made a block at a time and never held whole (:mod:`.plan`; refused above ``max_runs``).

    ``heal``: first move damaged files to the quarantine (:func:`musclepipe.pipeline.repair.heal`,
    the cheap check), so that this sweep recomputes their runs; they are listed in
    ``Summary.quarantined``.  The CLI heals (and reports) before it calls this.

    ``progress`` is an object with ``start(total, done)``, ``advance(ok, failed)`` and
    ``stop()`` (see :mod:`.progress`), or None.

    ``stop``: the :class:`~musclepipe.pipeline.interrupts.StopRequest` that SIGINT and SIGTERM
    set (the CLI's, installed for the whole command); by default one installed for this call.
    A stop ends the sweep with ``Summary.interrupted``; it is never raised.

    ``options``: all of the keywords above but ``stop`` as one :class:`SweepOptions` (then give
    none of them)."""
    given = SweepOptions(jobs, force, scheduler, dask_local, dask_cluster, chunk_size, progress, heal, max_runs)
    if options is None:
        options = given
    elif given != SweepOptions():
        raise InputError("give run_sweep its options either as keywords or as options=, not both")
    stop = StopRequest() if stop is None else stop
    plan = as_plan(config, runs, options.max_runs)
    with stop.installed():
        return _run_sweep(config, plan, data_dir, options, stop)


def _run_sweep(config, plan: Plan, data_dir, o: SweepOptions, stop: StopRequest) -> Summary:
    t_start = time.perf_counter()
    data = Path(data_dir).resolve()
    summary = Summary(config.name, plan.total)
    if data.exists() and not data.is_dir():
        raise InputError(f"--data {str(data_dir)!r} is not a directory")
    if o.heal and data.is_dir():
        from musclepipe.pipeline.repair import heal as _heal

        summary.quarantined = [str(p.path) for p in _heal(data)]
    # one sweep at a time writes here (.locks): taken before reading what is complete, so a
    # sweep that waited finds the runs the other one wrote complete
    lock = locks.acquire(data, stop, notify=_note_stderr, what=f"sweep {config.name}")
    held: list = []  # the backend, once there is one
    surveyed: list = []  # the survey, once made (a signal may end _execute after it)
    try:
        if not stop.requested:
            _execute(config, plan, data, data_dir, o, summary, stop, held, surveyed)
    except KeyboardInterrupt:  # the first signal, in work done in this process (stop.raising)
        stop.interrupted()
    finally:
        if o.progress is not None:
            o.progress.stop()
        for backend in held:
            backend.close()
        if stop.requested:
            remove_stale_temp_files(data)  # what killed workers were writing
        if lock is not None:
            lock.release()
    summary.interrupted = stop.requested
    sv = surveyed[0] if surveyed else None
    if sv is None or len(sv.ids) < plan.total:
        # stopped before (or while) the runs were surveyed: nothing ran, and counting them
        # would take as long as the survey (a minute at 10^7 runs) after a Ctrl-C
        summary.counted = False
        summary.wall_s = time.perf_counter() - t_start
        return summary
    summary.cached = plan.total - sv.n_todo
    # every run to do reported written ("ok" comes once its file is) or failed: the disk says the same
    reported = summary.computed + len(summary.failed) == sv.n_todo and not summary.errors
    if not reported or summary.interrupted or summary.lost:
        _count_on_disk(summary, data, plan, sv, o.force)
    summary.wall_s = time.perf_counter() - t_start
    return summary


def _execute(config, plan: Plan, data: Path, data_dir, o: SweepOptions, summary: Summary, stop: StopRequest,
             held: list, surveyed: list) -> Survey:
    """Survey the runs (writing the manifest's record meanwhile), start the executor (appended
    to ``held``), write the manifest and run the chunks."""
    from musclepipe.pipeline.record import RecordWriter
    from musclepipe.pipeline.store import check_data_dir

    check_data_dir(data)  # the first write of a sweep: a path Arrow cannot take stops it here
    record, prov = RecordWriter(data, config, now_iso()), provenance_in_background()
    try:
        try:
            sv = survey(plan, data, o.force, record, stop)
            surveyed.append(sv)
        except OSError as exc:
            raise InputError(f"cannot write to the data directory {str(data_dir)!r}: {exc.strerror or exc}") from None
        if stop.requested:
            return sv
        backend, prov = None, prov()  # its thread done before any worker starts
        if sv.n_todo and o.on_dask:
            backend = executors.dask(o.scheduler, o.dask_local, o.dask_cluster)  # before the manifest is written
            held.append(backend)
        try:
            (data / ("runs" if plan.traces else "summary")).mkdir(parents=True, exist_ok=True)
            summary.manifest = str(record.finish())
            remove_stale_temp_files(data)
        except OSError as exc:
            raise InputError(f"cannot write to the data directory {str(data_dir)!r}: {exc.strerror or exc}") from None
    finally:
        record.discard()
    if not sv.n_todo or stop.requested:
        return sv
    workers = backend.workers if backend is not None else min(max(1, o.jobs or _cpu_count()), sv.n_todo)
    if backend is None:
        if o.progress is not None:
            o.progress.note("loading the model kernels (a first use compiles them: ~10 s a model)")
        with stop.raising():  # loading (or compiling) kernels writes nothing of ours
            thaw = warm_up(sv.models)  # forked workers inherit the loaded kernels
        try:
            size = chunk_sizer(sv.n_todo, workers, o.chunk_size)
            workers = count_chunks(todo_blocks(plan, sv), sv.n_todo, size, workers,
                                   None if plan.traces else summary_chunk_runs(sv.n_todo, workers, o.chunk_size))
            backend = executors.inline() if workers == 1 else executors.process_pool(workers)
        except BaseException:
            thaw()
            raise
        backend.closers.append(thaw)  # once the workers are gone (Backend.close)
        held.append(backend)
    summary.executor = backend.name
    context = {
        "sweep": {"name": config.name, "config": None if config.path is None else str(Path(config.path).resolve()),
                  "config_sha256": config.source_sha256, "overrides": list(config.overrides)},
        "provenance": dict(prov, executor=backend.name),
    }
    # rows already written are not written again (a traced sweep over summarised runs)
    summarised = drop_rewritten_u64(data, np.unique(sv.ids)) if o.force else sv.summarised
    chunks = stream_chunks(todo_blocks(plan, sv), sv.n_todo, str(data), o.force, context, workers, o.chunk_size,
                           summarised if plan.traces or o.force else None)
    count = _Counter(summary, o.progress)
    if o.progress is not None:
        o.progress.start(plan.total, plan.total - sv.n_todo)
    in_flight: dict = {}  # future -> chunk
    before = {f.name for f in summary_files(data)} if backend.lost is not None else None
    try:
        _drive(backend, chunks, in_flight, count, stop)
    except KeyboardInterrupt:  # the first signal, in a chunk computed in this process
        stop.interrupted()
    except BackendLost as exc:
        summary.lost = str(exc)
        return sv
    if stop.requested:
        if o.progress is not None:
            o.progress.note("interrupted: finishing running chunks")
        _wind_down(backend, in_flight, count, stop)
    elif before is not None:
        _remove_repeats(data, before, sv, summary)
    return sv


def _remove_repeats(data: Path, before: set, sv: Survey, summary: Summary) -> None:
    """After a Dask sweep: rows its files repeat (:func:`.duplicates.repeated_since`) are removed
    at once, under the lock the sweep holds, with one line; none is the usual case."""
    from musclepipe.pipeline.duplicates import remove_duplicates, repeated_since

    if repeated_since(data, before, sv.summarised):
        try:
            found = remove_duplicates(data)
        except OSError as exc:
            summary.errors.append((None, f"repeated summary rows left ({exc}); `musclepipe verify --repair` removes them"))
            return
        _note_stderr(f"sweep {summary.name}: removed {found.line()} (a retried or orphaned Dask task)")


def _count_on_disk(summary: Summary, data: Path, plan: Plan, sv: Survey, force: bool) -> None:
    """``computed`` and ``missing`` from the runs complete on disk now: chunks that finished
    while a stop was handled, or in a worker killed before it could report, count too."""
    done = complete_u64(data, plan.traces)
    there = isin_sorted(done, sv.ids)
    if not force:
        summary.computed = int((there & sv.todo).sum())
    failed = isin_sorted(np.unique(ids_u64([r.run_id for r, _ in summary.failed])), sv.ids)
    summary.missing = int((~there & ~failed).sum())


def _note_stderr(line: str) -> None:
    print(line, file=sys.stderr, flush=True)


def _cpu_count() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except AttributeError:
        return os.cpu_count() or 1


__all__ = ["run_sweep", "SweepOptions", "run_chunk", "plan_chunks", "Chunk", "Summary", "warm_up"]
