"""Summary rows of a sweep: one Parquet file per chunk under ``DIR/summary/``.

    DIR/summary/<digest>.parquet    the summary rows (:mod:`musclepipe.numerics.summary`) of one
                                    chunk's runs; <digest>: SHA-256 of its sorted run ids

A worker computes each run's row from the kernel's full-resolution float64 output, before the
trace options (``every``, ``precision``, ``columns``) thin what a trace file keeps, so a run's
summary is the same whatever its traces hold, or whether it has any.  A run is complete when its
row exists (and its trace file, when the sweep keeps traces).

**One schema for every file**: every parameter is a column (the thesis's value where a run does
not change it), not only those a sweep varies, so files of different sweeps in one directory
share one schema and a plain one-line read (pyarrow, pandas, DuckDB, polars) never meets
differing columns.  Constant columns cost a few bytes per file after zstd.

Every read of the summaries goes through :func:`read_summaries` (and :func:`summarised_ids`),
so a check of the files (checksums, quarantine) has one place to go.
"""

from __future__ import annotations

import functools
import hashlib
import os
from pathlib import Path

from musclepipe.model.parameters import THESIS
from musclepipe.pipeline.io import write_parquet

SUMMARY = "summary"
#: every parameter, in the thesis's order: the parameter columns of every summary file
PARAMETERS = tuple(p.name for p in THESIS)
#: the sample columns :func:`~musclepipe.numerics.summary.summarize_columns` reads (Ia only
#: for the models with a reflex): a summaries-only sweep asks the kernel for these alone
NEEDED = ("total_length_mm", "ce_length_mm", "ce_velocity_cm_s", "se_force_N", "work_ce_J", "work_load_J",
          "dissipated_J", "stored_energy_change_J", "stimulus_count")
REFLEX_NEEDED = ("ia_rate_hz",)


def summary_dir(data: Path) -> Path:
    return Path(data) / SUMMARY


def kernel_columns(model: int, trace_columns: tuple[str, ...] | None, traces: bool) -> tuple[str, ...] | None:
    """The columns to ask the kernel for: the summary's, plus the traces' (None: all)."""
    from musclepipe.model.catalogue import get_model
    from musclepipe.numerics.solve import COLUMNS

    need = set(NEEDED) | (set(REFLEX_NEEDED) if get_model(model).reflex else set())
    if traces:
        if trace_columns is None:
            return None
        need |= set(trace_columns)
    return tuple(c for c in COLUMNS if c in need)


def summary_row(frame, run_id: str) -> dict:
    """The summary row of one run's frame (full resolution, float64), with its run id:
    ``summarize(frame)``, with each column read from the frame once (``summarize`` asks the
    frame for a column each time it needs it, and pandas's lookups by name cost more than the
    arithmetic)."""
    import pandas as pd

    from musclepipe.numerics.summary import summarize_columns

    view = pd.DataFrame(frame, copy=False)  # without attrs: pandas copies them into every column
    names = tuple(view.columns)
    view.columns = _plain_index(names)  # the view's own labels: lookups in an object Index cost less
    row = summarize_columns({c: view[c].to_numpy() for c in names}, frame.attrs.get("musclepipe", {}))
    row["run_id"] = run_id
    return row


@functools.lru_cache(maxsize=64)
def _plain_index(names: tuple[str, ...]):
    import pandas as pd

    return pd.Index(names, dtype=object)


def chunk_digest(run_ids) -> str:
    return hashlib.sha256("\n".join(sorted(run_ids)).encode()).hexdigest()[:16]


def write_summaries(data: Path, rows: list[dict], metadata: dict | None = None) -> tuple[Path, int]:
    """The rows of one chunk as one file (atomic, content-addressed); returns (path, bytes)."""
    from musclepipe.numerics.summary import to_table

    path = summary_dir(data) / f"{chunk_digest(r['run_id'] for r in rows)}.parquet"
    return path, write_parquet(to_table(rows, parameters=PARAMETERS), path, metadata)


def summary_files(data: Path) -> list[Path]:
    root = summary_dir(data)
    if not root.is_dir():
        return []
    return sorted(Path(f.path) for f in os.scandir(root)
                  if f.name.endswith(".parquet") and not f.name.startswith((".", "_")))


def _read_files(files: list[Path], columns: list[str] | None):
    """The rows of ``files`` as one table, as a ``pyarrow.dataset`` read of them gives it: the
    first file's columns (``columns`` of them, in that order, and ``__filename``: the file's
    path), null where a later file lacks one.  Read one file at a time (each closed before the
    next: a dataset of 10^7 runs has thousands), with ``ParquetFile``: ``pyarrow.dataset``
    imports pandas, which nothing else on a summaries-only path needs."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from musclepipe.numerics.arrow_arrays import array

    schema = None
    tables = []
    for f in files:
        # page checksums verified as the pages are read (pipeline.io writes them): a flipped
        # byte is an error here, not a silently different number
        with pq.ParquetFile(f, page_checksum_verification=True) as pf:
            have = pf.schema_arrow.remove_metadata()
            if schema is None:
                schema = _projection(have, columns, f)
            t = pf.read(columns=[c.name for c in schema if c.name in have.names])
        cols = []
        for field in schema:
            if field.name == "__filename":  # an Arrow scalar: a Python str would import pandas
                cols.append(pa.repeat(array([str(f)], pa.string())[0], t.num_rows))
            elif field.name in have.names:
                cols.append(t.column(field.name).cast(field.type))
            else:
                cols.append(pa.nulls(t.num_rows, field.type))
        tables.append(pa.Table.from_arrays(cols, schema=schema))
    return pa.concat_tables(tables)


def _projection(first, columns: list[str] | None, path: Path):
    """The schema of :func:`_read_files`' table: ``columns`` (all: None) of the first file's."""
    import pyarrow as pa

    fields = []
    for name in first.names if columns is None else columns:
        if name == "__filename":
            fields.append(pa.field(name, pa.string()))
        elif first.get_field_index(name) < 0:
            raise pa.ArrowInvalid(f"no column {name!r} in {path}")
        else:
            fields.append(first.field(name))
    return pa.schema(fields)


def _read(files: list[Path], columns: list[str] | None):
    """One read of ``files`` (:func:`_read_files`); (table, unreadable files).  Only when that
    read fails are the files opened one by one, to leave out those that cannot be read
    (truncated, zero bytes, not Parquet): their runs then count as not summarised, and the next
    sweep computes them."""
    import pyarrow as pa

    from musclepipe.pipeline.integrity import whole_files

    files, damaged = whole_files(files)  # a damaged page in any column, not only those read
    try:
        return (_read_files(files, columns) if files else None), damaged
    except (pa.ArrowException, OSError):
        pass
    good, bad = [], damaged
    for f in files:
        try:
            _read_files([f], columns)
            good.append(f)
        except (pa.ArrowException, OSError):
            bad.append(f)
    return (_read_files(good, columns) if good else None), bad


def damaged_summary_files(data: Path) -> list[Path]:
    """Summary files that cannot be read whole, every page checksum verified (their runs are not
    counted as summarised).  All columns: a flipped byte in any of them counts."""
    return _read(summary_files(data), None)[1]


def read_summaries(data: Path, columns: list[str] | None = None):
    """Every summary row under ``DIR/summary`` as one ``pyarrow.Table``, in one dataset read
    (None when there are none).  A run summarised twice (e.g. two sweeps that computed it at
    once) appears once: its rows are the same bits."""
    files = summary_files(data)
    if not files:
        return None
    table, _ = _read(files, columns)
    if table is None or (columns is not None and "run_id" not in columns):
        return table
    ids = table.column("run_id")
    if len(ids.unique()) == len(ids):
        return table
    return table.filter(_first_occurrence(ids))


def _first_occurrence(ids):
    import numpy as np
    import pyarrow as pa

    _, first = np.unique(np.asarray(ids.to_pylist(), dtype=str), return_index=True)
    mask = np.zeros(len(ids), dtype=bool)
    mask[first] = True
    return pa.array(mask)


def summary_index(data: Path) -> dict[str, list[str]]:
    """Summary file -> the run ids it holds (one dataset read of the run_id column; unreadable
    files are left out)."""
    files = summary_files(data)
    if not files:
        return {}
    t, _ = _read(files, ["run_id", "__filename"])
    out: dict[str, list[str]] = {}
    if t is None:
        return out
    for run_id, name in zip(t.column("run_id").to_pylist(), t.column("__filename").to_pylist()):
        out.setdefault(name, []).append(run_id)
    return out


def summarised_ids(data: Path) -> set[str]:
    """The run ids that have a summary row."""
    return {i for ids in summary_index(data).values() for i in ids}


def drop_rewritten(data: Path, run_ids: set[str]) -> set[str]:
    """Before ``--force`` recomputes ``run_ids``: remove the summary files that hold only those
    runs (their rows are written again), and return the ids among ``run_ids`` that stay
    summarised in other files (the workers do not write those rows twice)."""
    kept: set[str] = set()
    for name, ids in summary_index(data).items():
        if set(ids) <= run_ids:
            Path(name).unlink(missing_ok=True)
        else:
            kept |= set(ids) & run_ids
    return kept


def drop_rewritten_u64(data: Path, run_ids):
    """:func:`drop_rewritten` for ids as a sorted uint64 array; the ids kept, sorted."""
    import numpy as np

    from musclepipe.pipeline.runids import ids_u64, isin_sorted

    kept = []
    for name, ids in summary_index(data).items():
        u = ids_u64(ids)
        inside = isin_sorted(run_ids, u)
        if inside.all():
            Path(name).unlink(missing_ok=True)
        else:
            kept.append(u[inside])
    return np.unique(np.concatenate(kept)) if kept else np.zeros(0, dtype=np.uint64)


def traced_by_sweep(data: Path) -> set[str]:
    """Ids of runs whose summary was written by a sweep that keeps traces (the file's metadata
    says so): ``status`` counts them complete only with their trace file, as ``sweep`` does."""
    from musclepipe.pipeline.io import read_metadata

    out: set[str] = set()
    for name, ids in summary_index(data).items():
        try:
            if read_metadata(name).get("traces", True):
                out.update(ids)
        except (OSError, ValueError):
            continue
    return out
