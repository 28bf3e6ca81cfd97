"""Chunks of a sweep: runs grouped for ``simulate_batch``, and what a worker does with one.

Runs of one model that share everything the kernel call shares (duration, protocol, RK4
substeps, fine-step window, sample period, output options) go to
:func:`musclepipe.simulate_batch` together, at most ``MAX_CHUNK_SAMPLES`` samples at a time.
The substeps are passed explicitly, so every run's numbers are those of ``simulate()`` for that
run alone, whatever it is batched with: the same bits on every executor.  A worker writes the
files itself (:func:`run_chunk`): one summary file for the chunk (:mod:`.summaries`) and, when
the sweep keeps traces, one trace file per run; it returns a few numbers per run.

A summaries-only chunk holds up to ``MAX_SUMMARY_CHUNK_RUNS`` runs (one file, so few files and
few bytes of Parquet footers per run); the worker computes its rows with
:func:`musclepipe.numerics.batch_summary.summarize_batch` (straight from the kernel's output, no
DataFrame per run; the kernel keeps the energy terms and the stimulus count at the last sample
only) in one call, which holds one kernel call's output at a time, each call writing the
output buffer the previous one used (:mod:`musclepipe.numerics.buffers`).  A run that diverges,
or that ``simulate_batch`` rejects as a combination (an :class:`~musclepipe.errors.InputError`
for one run of a chunk: the chunk is then retried a kernel call's worth of runs at a time,
:func:`_pieces`, and a piece that fails again run by run), is recorded in
``DIR/failed/<run_id>.json``.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

from musclepipe.errors import InputError
from musclepipe.pipeline.config import unpack_relations
from musclepipe.pipeline.expand import Run
from musclepipe.pipeline.io import HOST, write_json_atomic, write_parquet
from musclepipe.pipeline.store import FAILED, failure_path, run_path, run_table
from musclepipe.pipeline.summaries import kernel_columns, summary_row, write_summaries

#: most samples (runs x samples per run) of a chunk with traces: ~0.5 GB of output at most
MAX_CHUNK_SAMPLES = 200_000
MAX_CHUNK_RUNS = 16
#: most runs of a summaries-only chunk (~1.5 s of one core for 2-s Model-4 runs): one file each
MAX_SUMMARY_CHUNK_RUNS = 2_000


def now_iso(t: float | None = None) -> str:
    return datetime.fromtimestamp(time.time() if t is None else t, timezone.utc).isoformat(timespec="milliseconds")


@dataclass(frozen=True)
class Chunk:
    data_dir: str
    runs: tuple[Run, ...]
    force: bool
    context: dict = field(compare=False)  # {"sweep": {...}, "provenance": {...}}
    #: ids of its runs that have a summary row already (computed again for their traces only)
    summarised: frozenset = frozenset()

    @property
    def first(self) -> Run:
        return self.runs[0]


def n_samples(run: Run) -> int:
    return int(math.floor(run.duration / run.filter_period + 1e-9)) + 1


def plan_chunks(runs: list[Run], data_dir: str, force: bool, context: dict, workers: int,
                chunk_size: int | None = None) -> list[Chunk]:
    """Group runs that may share a kernel call; cut groups into chunks; longest first."""
    chunks = list(stream_chunks([runs], len(runs), data_dir, force, context, workers, chunk_size))
    chunks.sort(key=lambda c: -len(c.runs) * n_samples(c.first))
    return chunks


def chunk_sizer(n: int, workers: int, chunk_size: int | None = None):
    """The runs of a chunk whose first run is ``run``, in a sweep of ``n`` runs to do on
    ``workers``: at least 4 chunks per worker, at most MAX_CHUNK_RUNS with traces (and
    MAX_CHUNK_SAMPLES samples), MAX_SUMMARY_CHUNK_RUNS without (memory is bounded by
    ``summarize_batch`` then, whatever the chunk's size)."""
    auto = _four_per_worker(n, workers)

    def size(run: Run) -> int:
        if run.output.traces:
            cap = max(1, MAX_CHUNK_SAMPLES // n_samples(run))
            return max(1, min(chunk_size or min(auto, MAX_CHUNK_RUNS), cap))
        return summary_chunk_runs(n, workers, chunk_size)

    return size


def count_chunks(blocks, n: int, size, enough: int, per_chunk: int | None = None) -> int:
    """How many chunks the ``n`` runs to do (coming in ``blocks``) make, up to ``enough`` (to
    start no more local workers than chunks), from the runs per group, without keeping them:
    read until ``enough`` are seen.  ``per_chunk``: the runs of every chunk, when that is known
    (summaries only): they make at least n / per_chunk chunks, and are not read when that is
    enough."""
    if per_chunk is not None and math.ceil(n / per_chunk) >= enough:
        return enough
    groups: dict[tuple, list] = {}
    count = 0
    for block in blocks:
        for r in block:
            g = groups.get(r.group_key())
            if g is None:
                groups[r.group_key()] = [size(r), 1]
            else:
                g[1] += 1
        count = sum(math.ceil(k / s) for s, k in groups.values())
        if count >= enough:
            break
    return min(count, enough)


def summary_chunk_runs(n: int, workers: int, chunk_size: int | None = None) -> int:
    """The runs of every summaries-only chunk (:func:`chunk_sizer`): the same for each run."""
    return max(1, chunk_size or min(_four_per_worker(n, workers), MAX_SUMMARY_CHUNK_RUNS))


def _four_per_worker(n: int, workers: int) -> int:
    """The runs of a chunk when ``n`` runs make 4 chunks per worker."""
    return max(1, math.ceil(n / (4 * max(1, workers))))


def stream_chunks(blocks, n: int, data_dir: str, force: bool, context: dict, workers: int,
                  chunk_size: int | None = None, summarised=None):
    """The chunks of ``n`` runs that come in ``blocks`` (lists), made as the runs come: runs that
    may share a kernel call (:meth:`Run.group_key`) are collected per group, and a group's runs
    go out as a chunk each time it holds a chunk's worth (the rest at the end), so at most a
    chunk's worth per group is held.  The chunks are the same as cutting each group of the
    whole list in order.  ``summarised``: sorted uint64 ids of runs that have a summary row
    already (a chunk then computes them for their traces only)."""
    from musclepipe.pipeline.runids import ids_u64, isin_sorted

    size = chunk_sizer(n, workers, chunk_size)

    def chunk(runs):
        done = frozenset()
        if summarised is not None and len(summarised):
            mask = isin_sorted(summarised, ids_u64([r.run_id for r in runs]))
            done = frozenset(r.run_id for r, m in zip(runs, mask) if m)
        return Chunk(data_dir, tuple(runs), force, context, done)

    groups: dict[tuple, tuple[int, list]] = {}
    for block in blocks:
        for r in block:
            key = r.group_key()
            g = groups.get(key)
            if g is None:
                g = groups[key] = (size(r), [])
            g[1].append(r)
            if len(g[1]) >= g[0]:
                yield chunk(g[1])
                groups[key] = (g[0], [])
    for _, rest in groups.values():
        if rest:
            yield chunk(rest)


def _simulate(runs: list[Run]):
    """simulate_batch over runs of one group -> [(run, frame, error)], and seconds spent; for a
    summaries-only group, summarize_batch -> [(run, summary row, error)] (no frames: the rows
    straight from the kernel's output, the same bits as ``summarize`` of the frames).

    If the batch call rejects its input (InputError, or anything unexpected), its runs are tried
    again a kernel call's worth at a time (:func:`_pieces`) and, in a piece that fails again, each
    run alone, so one bad combination fails one run, not its chunk."""
    first = runs[0]
    kw = dict(twitch=first.twitch, end=_end(first.end), reflex_phase=_phase(first.reflex_phase),
              substeps=first.substeps, relations=unpack_relations(first.relations), excitation=first.excitation)
    if first.output.traces:
        from musclepipe.numerics.solve import simulate_batch as batch

        # the kernel then computes and keeps only these: the summary's and the traces'
        cols = kernel_columns(first.model, first.output.columns, True)
        kw["columns"] = None if cols is None else [c for c in cols if c != "time_s"]
    else:
        from musclepipe.numerics.batch_summary import summarize_batch as batch

        kw["energy"] = first.output.energy

    def call(rs):
        from musclepipe.numerics.solve import RunSpec

        specs = [RunSpec(r.frequency, r.load, dict(r.overrides)) for r in rs]
        return [(b.frame if first.output.traces else b.row, b.error)
                for b in batch(first.model, specs, first.duration, **kw)]

    t0 = time.perf_counter()
    try:
        res = call(runs)
        return [(r, value, _clean(error)) for r, (value, error) in zip(runs, res)], time.perf_counter() - t0
    except Exception:  # noqa: BLE001 - isolate the culprit below
        pass
    pieces = list(_pieces(runs))
    out = []
    if len(pieces) > 1:
        for piece in pieces:
            out.extend(_simulate(piece)[0])
        return out, time.perf_counter() - t0
    for r in runs:
        try:
            value, error = call([r])[0]
            out.append((r, value, _clean(error)))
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


def _pieces(runs: list[Run]):
    """Runs in groups of one kernel call each (``simulate_batch``'s own split), for a
    summaries-only chunk whose call failed; with traces, the chunk is one group (its size is
    bounded already)."""
    first = runs[0]
    if first.output.traces:
        yield runs
        return
    from musclepipe.model.catalogue import get_model
    from musclepipe.numerics.batch_summary import summary_columns
    from musclepipe.numerics.solve import chunk_runs

    full, _ = summary_columns(get_model(first.model).reflex, first.end == "held_then_free")
    size = chunk_runs(n_samples(first), len(full))
    for i in range(0, len(runs), size):
        yield runs[i:i + size]


def run_chunk(chunk: Chunk) -> list[dict]:
    """Simulate the runs of one chunk; write their summary rows (one file) and, when the sweep
    keeps traces, then the trace files that are missing (all of them with ``force``): a trace
    file is never there without its summary row, so a killed chunk leaves its runs either
    complete or to do.  Returns one small dict per run: run_id, status (ok / failed / error),
    error, simulate_s, write_s, bytes."""
    data = Path(chunk.data_dir)
    traces = chunk.first.output.traces
    failed_dir = data / FAILED
    had_failed = set(os.listdir(failed_dir)) if failed_dir.is_dir() else set()
    outcomes, rows, kept = [], [], []
    prov = dict(chunk.context.get("provenance", {}))
    prov.update(host=HOST, pid=os.getpid(), started=now_iso())
    results, sim_total = _simulate(list(chunk.runs))
    for r, frame, error in results:
        t0 = time.perf_counter()
        o = {"run_id": r.run_id, "status": "ok", "simulate_s": sim_total / len(chunk.runs), "bytes": 0}
        outcomes.append(o)
        if frame is not None:
            if r.run_id not in chunk.summarised:  # a summaries-only chunk has the row itself
                rows.append(summary_row(frame, r.run_id) if traces else dict(frame, run_id=r.run_id))
            if traces:
                kept.append((r, frame, o))
        else:
            o.update(status="failed", error=error)
            _record_failure(data, chunk, r, error, prov, o)
        o["write_s"] = time.perf_counter() - t0
        del frame
    del results
    prov.update(batch_size=len(chunk.runs), batch_simulate_s=round(sim_total, 6))
    if rows:
        _write_rows(data, chunk, rows, dict(prov, finished=now_iso()), outcomes)
    for r, frame, o in kept:
        if o["status"] != "ok":  # the summary file could not be written
            continue
        t0 = time.perf_counter()
        try:
            o["bytes"] += _write_trace(data, chunk, r, frame, prov, o["simulate_s"], t0)
        except OSError as exc:
            o.update(status="error", error=f"cannot write {r.relpath}: {exc.strerror or exc}")
        o["write_s"] += time.perf_counter() - t0
    for o in outcomes:
        if o["status"] == "ok" and f"{o['run_id']}.json" in had_failed:
            failure_path(data, o["run_id"]).unlink(missing_ok=True)
    return outcomes


def _sweep_info(chunk: Chunk, r: Run) -> dict:
    return dict(chunk.context.get("sweep", {}), grids=list(r.grids), labels=list(r.labels))


def _record_failure(data: Path, chunk: Chunk, r: Run, error: str, prov: dict, o: dict) -> None:
    try:
        write_json_atomic(failure_path(data, r.run_id), {
            "run_id": r.run_id, "error": error, "describe": r.describe(), "run": r.config,
            "sweep": _sweep_info(chunk, r), "provenance": dict(prov, finished=now_iso()),
        })
    except OSError as exc:
        o.update(status="error", error=f"cannot write the failure record {FAILED}/{r.run_id}.json: {exc.strerror or exc}")


def _write_trace(data: Path, chunk: Chunk, r: Run, frame, prov: dict, share: float, t0: float) -> int:
    """One run's trace file (unless it is there already and not ``force``); its bytes."""
    path = run_path(data, r)
    if not chunk.force and path.exists():  # a summary-less run of an earlier version or sweep
        return 0
    meta = dict(frame.attrs.get("musclepipe", {}))
    frame.attrs = {}  # pandas deep-copies attrs on every column access
    p = dict(prov, finished=now_iso(), wall_s=round(share + time.perf_counter() - t0, 6),
             simulate_s=round(share, 6))
    meta.update(run_id=r.run_id, run=r.config, output=r.output.canonical(), sweep=_sweep_info(chunk, r),
                provenance=p)
    return write_parquet(run_table(frame, r), path, meta)


def _write_rows(data: Path, chunk: Chunk, rows: list[dict], prov: dict, outcomes: list[dict]) -> None:
    """The chunk's summary file; if it cannot be written, its runs are errors (not complete)."""
    t0 = time.perf_counter()
    meta = {"sweep": dict(chunk.context.get("sweep", {})), "provenance": prov,
            "output": chunk.first.output.canonical(), "traces": chunk.first.output.traces,
            **({} if chunk.first.output.energy else {"energy": False})}
    try:
        _, nbytes = write_summaries(data, rows, meta)
    except OSError as exc:
        for o in outcomes:
            if o["status"] == "ok":
                o.update(status="error", error=f"cannot write the chunk's summary file: {exc.strerror or exc}")
        return
    ok = [o for o in outcomes if o["status"] == "ok"]
    for o in ok:
        o["bytes"] += nbytes / len(ok)
        o["write_s"] += (time.perf_counter() - t0) / len(ok)


def warm_up(models):
    """Load (or compile) the kernel of each model in this process: forked workers inherit it.
    Returns a function that undoes its freeze (below; a no-op when it made none), to call once
    the workers are gone.

    The first time, the kernels' modules (numba, its CPU target and the kernels' Python side:
    some 10^5 objects, ~10^3 of them garbage) are imported with the cyclic garbage collector
    paused and then frozen (``gc.freeze``, as the :mod:`gc` documentation advises before a fork):
    the ~250 collections the default threshold runs while they are made are a sixth of the
    loading (docs/performance.md), and frozen they are not traversed again, here or in the forked
    workers.  What the process held then stays uncollected until the returned function thaws it.
    The kernels themselves load (or compile: millions of objects of garbage) with the collector
    on."""
    import gc
    import sys

    thaw = _no_thaw
    if "musclepipe.numerics.batch_summary" not in sys.modules and gc.isenabled() and not gc.get_freeze_count():
        gc.disable()
        try:
            import musclepipe.numerics.batch_summary  # noqa: F401 - numba, its CPU target, the kernels' modules
        finally:
            gc.freeze()
            gc.enable()
        thaw = gc.unfreeze
    from musclepipe.numerics.warmup import compile_model

    try:
        for m in sorted(set(models)):
            compile_model(m)
    except BaseException:  # an interrupted compile: nothing of the sweep's is left to freeze for
        thaw()
        raise
    return thaw


def _no_thaw() -> None:
    pass
