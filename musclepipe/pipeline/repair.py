"""A dataset healed: every file checked (:mod:`.integrity`), a damaged one moved to the
quarantine, a quarantined manifest rebuilt (:mod:`.manifests`), and the summary files whose runs
are not recomputed yet listed.  Above the store and the summaries, which only read through the
integrity checks."""

from __future__ import annotations

import os
from pathlib import Path

from musclepipe.pipeline.integrity import QUARANTINE, Problem, check_file, dataset_files, quarantine


def heal(data: str | os.PathLike, full: bool = False, move: bool = True) -> list[Problem]:
    """Check every file of the dataset (:func:`dataset_files`); move each damaged one to the
    quarantine (unless ``move`` is false, or the move fails: a read-only disk) and return them."""
    data = Path(data)
    out = []
    for path in dataset_files(data):
        reason = check_file(path, full=full)
        if reason is None:
            continue
        moved, rebuilt = None, False
        if move:
            try:
                moved = quarantine(data, path, reason)
            except OSError:
                moved = None
        if moved is not None and path.parent.name == "sweeps":
            rebuilt = _rebuild(data, path)
        out.append(Problem(path, reason, moved, rebuilt))
    return out


def unrecovered(data: str | os.PathLike) -> list[tuple[Path, list[str]]]:
    """The summary files in the quarantine whose runs are not summarised again yet, each with
    those run ids: while there are any, the dataset is partial (a reader of it would silently
    use fewer runs than its sweeps hold).  A file whose ``run_id`` column cannot be read is left
    out (which runs it held is unknown)."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    from musclepipe.pipeline.summaries import summarised_ids

    root = Path(data) / QUARANTINE / "summary"
    if not root.is_dir():
        return []
    held = []
    for f in sorted(root.glob("*.parquet*")):
        if f.name.startswith(".") or f.name.endswith(".reason"):
            continue
        try:
            ids = pq.read_table(f, columns=["run_id"], page_checksum_verification=True).column("run_id").to_pylist()
        except (OSError, pa.ArrowException):
            continue
        held.append((f, [str(i) for i in ids]))
    if not held:
        return []
    there = summarised_ids(Path(data))
    out = []
    for f, ids in held:
        lost = sorted(set(ids) - there)
        if lost:
            out.append((f, lost))
    return out


def _rebuild(data: Path, path: Path) -> bool:
    """A quarantined manifest written again from the runs' records, where their config is
    unchanged (:func:`musclepipe.pipeline.manifests.rebuild_manifest`): ``status`` lists the sweep
    at once instead of "no sweeps"."""
    from musclepipe.pipeline.manifests import rebuild_manifest

    try:
        return rebuild_manifest(data, path.name) is not None
    except OSError:  # a full or read-only disk: the next sweep of its config writes it
        return False


__all__ = ["heal", "unrecovered"]
