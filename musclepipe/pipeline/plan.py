"""A sweep's runs as a plan: made a block at a time, never held whole.

A sweep of 10^7 runs cannot hold 10^7 :class:`~musclepipe.pipeline.expand.Run` objects (~1 kB
each: a resolved config per run) or sets of their ids as strings (~70 B each).  So the driver
keeps, per run, only its id as a 64-bit integer (a run id *is* 16 hex digits: 8 bytes) and one
byte saying whether it is to run; the runs themselves are made again, :data:`BLOCK` at a time,
when their chunks are submitted (:meth:`Plan.blocks`), and what is complete on disk is a sorted
``uint64`` array looked up with ``searchsorted`` (:func:`summarised_u64`).

:class:`Plan` wraps either a config (the runs made lazily by
:func:`musclepipe.pipeline.expand.iter_blocks`) or a list of runs a caller made itself (the
sensitivity and identify studies).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Iterator

import numpy as np

#: runs made at a time: big enough that per-block costs vanish, small enough that a block's
#: Run objects (~1 kB each) stay a few MB
BLOCK = 4096

from musclepipe.pipeline.runids import arrow_u64, ids_u64, isin_sorted, u64_hex  # noqa: F401 - the plan's id helpers, for callers


def summarised_u64(data: Path) -> np.ndarray:
    """The sorted, unique ids (uint64) of the runs that have a summary row: the ``run_id``
    column of every readable summary file, one file at a time, every page checksum verified (a
    damaged file is left out, as :func:`musclepipe.pipeline.summaries.summary_index` leaves it
    out).  File by file, not one dataset scan: a scan's read-ahead buffers, kept by Arrow's
    memory pool, grew the driver by ~110 bytes a run."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from musclepipe.pipeline.summaries import summary_files

    files, total = [], 0
    for f in summary_files(Path(data)):
        try:
            n = pq.ParquetFile(f).metadata.num_rows
        except (OSError, pa.ArrowException):
            continue
        files.append((f, n))
        total += n
    out = np.empty(total, dtype=np.uint64)  # filled in place: no list of parts, no concatenated copy
    at = 0
    for f, n in files:
        try:
            # a ParquetFile, not read_table: that loads pyarrow.dataset, which imports pandas
            col = pq.ParquetFile(f, page_checksum_verification=True).read(columns=["run_id"]).column("run_id")
        except (OSError, pa.ArrowException):
            continue
        if len(col) != n:
            continue
        out[at:at + n] = arrow_u64(col)
        at += n
    out = out[:at]
    out.sort()
    if len(out) < 2:
        return out
    first = np.empty(len(out), dtype=bool)
    first[0] = True
    np.not_equal(out[1:], out[:-1], out=first[1:])
    return out[first]


def traced_u64(data: Path) -> np.ndarray:
    """The sorted ids of the runs with a sound trace file."""
    from musclepipe.pipeline.store import complete_ids

    return np.unique(ids_u64(list(complete_ids(Path(data)))))


@dataclass
class Plan:
    """The runs of a sweep, in order, each once: ``total`` of them, made by ``blocks()``."""

    config: object
    total: int
    make_blocks: Callable[[], Iterator[list]]
    traces: bool
    #: the same runs as (run_id, model, frequency, describe, labels) tuples, made faster
    make_rows: Callable[[], Iterator[list]] | None = None

    def blocks(self) -> Iterator[list]:
        return self.make_blocks()

    def row_blocks(self) -> Iterator[list]:
        """The runs as (run_id, model, frequency, describe, labels) tuples, a block at a time."""
        if self.make_rows is not None:
            return self.make_rows()
        return ([(r.run_id, r.model, r.frequency, r.describe(), r.labels) for r in b] for b in self.blocks())

    @classmethod
    def of_config(cls, config, max_runs: int | None = None) -> "Plan":
        """The runs of ``config``, made lazily; refused (one line) above ``max_runs``."""
        from musclepipe.pipeline.expand import MAX_RUNS, check_run_count, iter_blocks, iter_row_blocks, unique_count

        check_run_count(config, MAX_RUNS if max_runs is None else max_runs)
        return cls(config, unique_count(config), lambda: iter_blocks(config, BLOCK), config.output.traces,
                   lambda: iter_row_blocks(config, BLOCK))

    @classmethod
    def of_runs(cls, config, runs: list) -> "Plan":
        """Runs a caller made (``expand``, ``point_runs``): ids repeated in the list run once."""
        seen: dict = {}
        for r in runs:
            seen.setdefault(r.run_id, r)
        runs = list(seen.values())
        return cls(config, len(runs), lambda: (runs[i:i + BLOCK] for i in range(0, len(runs), BLOCK)),
                   any(r.output.traces for r in runs))


@dataclass
class Survey:
    """What the driver holds of a sweep while it runs: per run its id (uint64, 8 bytes) and
    whether it is to run (1 byte), in the plan's order; the sorted ids summarised when it began."""

    ids: np.ndarray
    todo: np.ndarray
    summarised: np.ndarray
    models: set = field(default_factory=set)  # of the runs to do

    @property
    def n_todo(self) -> int:
        return int(self.todo.sum())


def complete_u64(data: Path, traces: bool) -> np.ndarray:
    """Sorted ids of the complete runs: summarised, and traced when the sweep keeps traces."""
    done = summarised_u64(data)
    return done[isin_sorted(traced_u64(data), done)] if traces else done


def survey(plan: Plan, data: Path, force: bool = False, record=None, stop=None) -> Survey:
    """One pass over the plan's runs, a block at a time: their ids, which are to run (not
    complete, or all with ``force``), and each block handed to ``record`` (the manifest being
    written), if given.  A stop request ends it early (the survey is then partial)."""
    summarised = summarised_u64(data)
    done = summarised[isin_sorted(traced_u64(data), summarised)] if plan.traces else summarised
    ids, todo, models = [], [], set()
    for block in plan.row_blocks():
        u = ids_u64([r[0] for r in block])
        ids.append(u)
        todo.append(np.ones(len(u), dtype=bool) if force else ~isin_sorted(done, u))
        if todo[-1].any():
            models.update({r[1] for r, t in zip(block, todo[-1]) if t})
        if record is not None:
            record.add(block, u)
        if stop is not None and stop.requested:
            break
    cat = (lambda parts, dt: np.concatenate(parts) if parts else np.zeros(0, dtype=dt))
    return Survey(cat(ids, np.uint64), cat(todo, bool), summarised, models)


def todo_blocks(plan: Plan, sv: Survey):
    """The plan's runs that are to run, a block at a time (the runs made again, in the same order)."""
    pos = 0
    for block in plan.blocks():
        mask = sv.todo[pos:pos + len(block)]
        pos += len(block)
        if mask.all():
            yield block
        elif mask.any():
            yield [r for r, t in zip(block, mask) if t]


def as_plan(config, runs, max_runs: int | None = None) -> Plan:
    """``runs`` as a :class:`Plan`: a Plan as it is, a list of runs, or (None) the config's own
    runs, made lazily."""
    if isinstance(runs, Plan):
        return runs
    return Plan.of_config(config, max_runs) if runs is None else Plan.of_runs(config, list(runs))


__all__ = ["Plan", "Survey", "survey", "todo_blocks", "as_plan", "complete_u64", "BLOCK", "ids_u64", "u64_hex",
           "arrow_u64", "isin_sorted", "summarised_u64", "traced_u64"]
