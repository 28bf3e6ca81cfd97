"""Chunks of a sweep: runs grouped for ``simulate_batch``, and what a worker does with one.

Runs of one model that share everything the kernel call shares (duration, protocol, RK4
substeps, fine-step window, sample period, output options) go to
:func:`musclepipe.simulate_batch` together, at most ``MAX_CHUNK_SAMPLES`` samples at a time.
The substeps are passed explicitly, so every run's numbers are those of ``simulate()`` for that
run alone, whatever it is batched with: the same bits on every executor.  A worker writes the
run files itself (:func:`run_chunk`) and returns a few numbers per run.  A run that diverges,
or that ``simulate_batch`` rejects as a combination (an :class:`~musclepipe.errors.InputError`
for one run of a chunk: the chunk is then retried run by run), is recorded in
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
from musclepipe.pipeline.store import failure_path, run_path, run_table

#: most samples (runs x samples per run) in one kernel call: ~0.5 GB of output at most
MAX_CHUNK_SAMPLES = 200_000
MAX_CHUNK_RUNS = 16


def now_iso(t: float | None = None) -> str:
    return datetime.fromtimestamp(time.time() if t is None else t, timezone.utc).isoformat(timespec="milliseconds")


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
              substeps=first.substeps, columns=None if cols is None else [c for c in cols if c != "time_s"],
              relations=unpack_relations(first.relations))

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
                nbytes = write_parquet(run_table(frame, r), run_path(data, r), meta)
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
