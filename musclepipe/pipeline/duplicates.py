"""Summary rows that repeat a run: found (``musclepipe verify``) and removed (``verify --repair``).

A sweep writes each run's row once (:mod:`.locks`: one sweep at a time per data directory).
Rows can still repeat in a directory written before that lock existed, by two sweeps of an
older musclepipe at once, or by a task a lost Dask client left running that finished after the
next sweep recomputed its runs.  Two rows of one run are the same numbers (a run's id is the
SHA-256 of everything it depends on), so which one stays does not matter; the row kept is the
one in the file whose name sorts first, so a repair is the same whoever runs it.  A file left
with no row is removed (with its checksum sidecar); any other file with repeated rows is written
again, atomically, under its own name, with its metadata and a new sidecar.
"""

from __future__ import annotations

import os
from dataclasses import dataclass
from pathlib import Path


@dataclass(frozen=True)
class Duplicates:
    """Repeated rows: ``rows`` in all; ``runs``: runs with more than one row; ``files``: file ->
    its rows that repeat a run kept elsewhere (or earlier in the same file)."""

    rows: int
    runs: int
    files: dict

    def line(self) -> str:
        return (f"{self.rows} duplicate summary rows ({self.runs} runs with more than one row, "
                f"in {len(self.files)} files)")


def find_duplicates(data: str | os.PathLike) -> Duplicates:
    """The repeated rows of ``DIR/summary``, from one read of the ``run_id`` column (and the file
    name) of every readable summary file, sorted by run id then file name."""
    import numpy as np
    import pyarrow.compute as pc

    from musclepipe.pipeline.summaries import _read, summary_files

    files = summary_files(Path(data))
    if not files:
        return Duplicates(0, 0, {})
    t, _ = _read(files, ["run_id", "__filename"])
    if t is None or t.num_rows < 2:
        return Duplicates(0, 0, {})
    order = pc.sort_indices(t, sort_keys=[("run_id", "ascending"), ("__filename", "ascending")])
    ids = t.column("run_id").take(order).combine_chunks()
    repeat = np.zeros(len(ids), dtype=bool)
    repeat[1:] = np.asarray(pc.equal(ids.slice(1), ids.slice(0, len(ids) - 1)), dtype=bool)
    n = int(repeat.sum())
    if n == 0:
        return Duplicates(0, 0, {})
    first = repeat.copy()
    first[1:] &= ~repeat[:-1]  # the first repeat of each run: one per run with several rows
    names = t.column("__filename").take(order).combine_chunks().filter(repeat)
    counts = pc.value_counts(names)
    per_file = {Path(v["values"].as_py()): v["counts"].as_py() for v in counts}
    return Duplicates(n, int(first.sum()), dict(sorted(per_file.items())))


def remove_duplicates(data: str | os.PathLike) -> Duplicates:
    """Remove the repeated rows (see the module's docstring); returns what was removed.  The
    caller holds the data directory's lock (:func:`musclepipe.pipeline.locks.acquire`), so no
    sweep writes meanwhile."""
    import numpy as np

    from musclepipe.pipeline.io import read_table, sidecar_path, write_parquet

    found = find_duplicates(data)
    if not found.rows:
        return found
    kept: set[str] = set()  # run ids whose row is kept, file by file in name order
    from musclepipe.pipeline.summaries import summary_files

    for f in summary_files(Path(data)):
        if f not in found.files:
            kept.update(_ids(f))
            continue
        table = read_table(f)
        ids = np.asarray(table.column("run_id").to_pylist(), dtype=object)
        keep = np.zeros(len(ids), dtype=bool)
        for i, run_id in enumerate(ids):
            if run_id not in kept:
                kept.add(run_id)
                keep[i] = True
        if not keep.any():
            f.unlink()
            sidecar_path(f).unlink(missing_ok=True)
        else:
            write_parquet(table.filter(keep), f)  # the schema and its metadata as they were
    return found


def repeated_since(data: str | os.PathLike, before: set[str], summarised) -> int:
    """Rows that files written since ``before`` (the summary files' names when a sweep began)
    repeat: among themselves, or runs in ``summarised`` (the sorted uint64 ids summarised
    then).  Reads only the new files' ``run_id`` column (8 bytes a run).  A Dask sweep asks this
    at its end: a task that a lost client left running, or one retried while its first worker
    still ran, may have written runs the sweep also wrote."""
    import numpy as np

    from musclepipe.pipeline.runids import arrow_u64, isin_sorted
    from musclepipe.pipeline.summaries import summary_files

    parts = []
    for f in summary_files(Path(data)):
        if f.name in before:
            continue
        try:
            parts.append(arrow_u64(_read_ids(f)))
        except (OSError, ValueError):
            continue
    if not parts:
        return 0
    new = np.concatenate(parts)
    new.sort()
    within = int((new[1:] == new[:-1]).sum()) if len(new) > 1 else 0
    return within + int(isin_sorted(summarised, new).sum())


def _read_ids(path: Path):
    from musclepipe.pipeline.io import read_table

    return read_table(path, columns=["run_id"]).column("run_id")


def _ids(path: Path) -> list[str]:
    from musclepipe.pipeline.io import read_table

    try:
        return read_table(path, columns=["run_id"]).column("run_id").to_pylist()
    except (OSError, ValueError):
        return []  # unreadable: left out of the dataset (and of find_duplicates) as well


__all__ = ["Duplicates", "find_duplicates", "remove_duplicates", "repeated_since"]
