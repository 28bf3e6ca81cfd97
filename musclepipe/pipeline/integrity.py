"""Damaged files in a data directory: found, moved aside to ``DIR/quarantine/``, recomputed.

A file of a data directory can be damaged after it was written whole (:mod:`.io` writes
atomically and fsyncs): a disk or copy that truncates it, zeroes it or flips a byte.  Two checks:

* **cheap** (:func:`check_file`, ``full=False``): size, ``PAR1`` at both ends, a footer length
  that fits.  One ``stat`` and one 4-byte and one 8-byte read a file: what ``status``,
  ``analyze`` and ``sweep`` run on every file, every time.  It catches a truncated, zero-byte or
  garbage file, not a flipped byte inside it.  A summary file (``DIR/summary``: what every
  command reads) is read whole there as well, every page's checksum verified
  (:func:`pages_problem`): a flipped byte in any of its columns makes the file damaged, so its
  runs count as missing, not only one in the ``run_id`` column that says which runs it holds.
* **full** (``full=True``, ``musclepipe verify``): also the size and SHA-256 recorded in the
  file's sidecar when it was written (:func:`musclepipe.pipeline.io.sidecar_path`), and every
  page read with its Parquet page checksum verified.

A damaged file goes to ``DIR/quarantine/<its path under DIR>`` (kept, never deleted; its
sidecar goes with it) with a one-line ``<name>.reason`` beside it; a run file's absence is the
run being missing, so the next ``sweep`` recomputes it (the same bits: a run's numbers depend on
its config only).  A damaged sweep manifest (JSON) goes there too; the next ``sweep`` of its
config writes it again.
"""

from __future__ import annotations

import json
import os
from dataclasses import dataclass
from datetime import datetime, timezone
from pathlib import Path

from musclepipe.errors import MusclepipeError
from musclepipe.pipeline.io import _fsync_dir, _mkdirs, sidecar_path, write_bytes_atomic
from musclepipe.pipeline.jsonfiles import checked_manifest, load_json

QUARANTINE = "quarantine"
MAGIC = b"PAR1"
#: the folders of DIR that hold files of the dataset (Parquet, or JSON manifests)
CHECKED = ("runs", "summary", "processed", "sweeps")
_HEALED_BY = {"runs": "the next `musclepipe sweep` recomputes it",
              "summary": "the next `musclepipe sweep` recomputes it",
              "processed": "the next `musclepipe analyze` writes it again",
              "sweeps": "the next `musclepipe sweep` of its config writes it again"}


class DamagedFile(MusclepipeError, OSError):
    """A file of the dataset is damaged (``path``, ``reason``)."""

    def __init__(self, path: Path, reason: str):
        super().__init__(f"{str(path)!r} is damaged: {reason}")
        self.path, self.reason = Path(path), reason


@dataclass(frozen=True)
class Problem:
    path: Path  # where it was
    reason: str
    moved_to: Path | None  # in DIR/quarantine, or None (not moved: read-only, or gone)
    rebuilt: bool = False  # a manifest written again at once, from the runs' records

    def line(self, data: Path) -> str:
        """One line for the user."""
        rel = _relative(data, self.path)
        if self.moved_to is None:
            return f"damaged {rel}: {self.reason}; left in place (could not move it)"
        healed = ("rebuilt from the config its runs record" if self.rebuilt
                  else _HEALED_BY.get(Path(rel).parts[0], _HEALED_BY["runs"]))
        return f"damaged {rel}: {self.reason}; moved to {_relative(data, self.moved_to)}; {healed}"


def _relative(data: Path, path: Path) -> str:
    try:
        return str(Path(path).relative_to(data))
    except ValueError:
        return str(path)


# ----------------------------------------------------------------------------- checks


def _parquet_footer(path: Path, size: int) -> str | None:
    if size == 0:
        return "zero-byte file"
    if size < 12:
        return f"truncated ({size} bytes)"
    with open(path, "rb") as f:
        head = f.read(4)
        f.seek(-8, os.SEEK_END)
        tail = f.read(8)
    if head != MAGIC:
        return f"not a Parquet file ({size} bytes of something else)"
    if tail[4:] != MAGIC:
        return f"truncated or overwritten ({size} bytes, no Parquet footer at its end)"
    if int.from_bytes(tail[:4], "little") + 12 > size:
        return f"truncated ({size} bytes, shorter than its footer says)"
    return None


def read_record(path: Path) -> dict | None:
    """The size and SHA-256 recorded when ``path`` was written, or None (no readable sidecar)."""
    try:
        rec = json.loads(sidecar_path(path).read_bytes())
        return rec if isinstance(rec, dict) and {"size", "sha256"} <= rec.keys() else None
    except (OSError, ValueError):
        return None


def _sha256(path: Path) -> str:
    import hashlib

    with open(path, "rb") as f:
        return hashlib.file_digest(f, "sha256").hexdigest()


def _full_parquet(path: Path, size: int) -> str | None:
    import pyarrow as pa
    import pyarrow.parquet as pq

    rec = read_record(path)
    if rec is not None:
        if rec["size"] != size:
            return f"{size} bytes, {rec['size']} when written"
        if rec["sha256"] != _sha256(path):
            return "SHA-256 differs from the one recorded when it was written"
    try:
        pf = pq.ParquetFile(path, page_checksum_verification=True)
        for i in range(pf.num_row_groups):
            pf.read_row_group(i)
    except (OSError, pa.ArrowException) as exc:
        return f"unreadable: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
    return None


#: (path, size, mtime_ns, inode) -> what :func:`pages_problem` found: a file read whole once per
#: process however many readers ask (``heal``, then the reads of :mod:`.summaries`)
_PAGES_SEEN: dict[tuple, str | None] = {}


def pages_problem(path: str | os.PathLike) -> str | None:
    """What is wrong with a Parquet file read whole, every page's checksum verified (None: it
    reads whole).  Remembered by size, mtime and inode, so a file is read once a command."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    try:
        st = path.stat()
    except FileNotFoundError:
        return None
    except OSError as exc:
        return f"unreadable: {exc.strerror or exc}"
    key = (str(path), st.st_size, st.st_mtime_ns, st.st_ino)
    if key not in _PAGES_SEEN:
        try:
            pf = pq.ParquetFile(path, page_checksum_verification=True)
            for i in range(pf.num_row_groups):
                pf.read_row_group(i)
            _PAGES_SEEN[key] = None
        except (OSError, pa.ArrowException) as exc:
            _PAGES_SEEN[key] = f"unreadable: {str(exc).splitlines()[0] if str(exc) else type(exc).__name__}"
    return _PAGES_SEEN[key]


def whole_files(files) -> tuple[list[Path], list[Path]]:
    """``files`` split into those that read whole (every page's checksum verified) and those
    that do not: what a reader of the summaries uses, so that a damaged page makes the file's
    runs missing instead of being read around (a read of one column never opens the others)."""
    good, bad = [], []
    for f in files:
        (bad if pages_problem(f) else good).append(Path(f))
    return good, bad


def _json_problem(path: Path, size: int) -> str | None:
    if Path(path).parent.name == "sweeps":
        return checked_manifest(path)[1]
    if size == 0:
        return "zero-byte file"
    try:
        load_json(Path(path).read_bytes())
    except ValueError as exc:
        return str(exc)
    return None


def check_file(path: str | os.PathLike, full: bool = False) -> str | None:
    """What is wrong with one file of the dataset (Parquet or JSON), or None.  ``full``: also
    the recorded SHA-256 and every page's checksum (reads the whole file)."""
    path = Path(path)
    try:
        size = path.stat().st_size
        if path.suffix == ".json":
            return _json_problem(path, size)
        found = _parquet_footer(path, size)
        if found is None and full:
            return _full_parquet(path, size)
        if found is None and path.parent.name == "summary":  # read by every command: read whole
            return pages_problem(path)
        return found
    except FileNotFoundError:
        return None  # gone (moved or replaced meanwhile): nothing to report
    except OSError as exc:
        return f"unreadable: {exc.strerror or exc}"


def dataset_files(data: Path):
    """Every file :func:`heal` and ``verify`` check: Parquet under runs/, summary/, processed/
    and the manifests under sweeps/ (not temporary files or sidecars: their names start with
    ``.``)."""
    for sub in CHECKED:
        root = Path(data) / sub
        if not root.is_dir():
            continue
        for dirpath, dirs, files in os.walk(root):
            dirs[:] = sorted(d for d in dirs if not d.startswith("."))
            for name in sorted(files):
                if not name.startswith((".", "_")) and name.endswith((".parquet", ".json")):
                    yield Path(dirpath) / name


# ----------------------------------------------------------------------------- quarantine


def quarantine(data: str | os.PathLike, path: str | os.PathLike, reason: str) -> Path | None:
    """Move ``path`` (and its sidecar) to ``DIR/quarantine/<its path under DIR>`` with a
    one-line ``.reason`` beside it; return where it went, or None if it was gone already.
    A second damaged copy of the same path gets a time suffix (nothing is overwritten)."""
    data, path = Path(data), Path(path)
    rel = Path(_relative(data, path))
    dest = data / QUARANTINE / (rel if not rel.is_absolute() else rel.name)
    stamp = datetime.now(timezone.utc).strftime("%Y%m%dT%H%M%S.%fZ")
    if dest.exists():
        dest = dest.with_name(f"{dest.name}.{stamp}")
    _mkdirs(dest.parent)
    try:
        os.replace(path, dest)
    except FileNotFoundError:
        return None
    try:
        os.replace(sidecar_path(path), sidecar_path(dest))
    except FileNotFoundError:
        pass
    _fsync_dir(path.parent)
    write_bytes_atomic(dest.with_name(dest.name + ".reason"), f"{stamp} {rel}: {reason}\n".encode())
    return dest


__all__ = ["check_file", "pages_problem", "whole_files", "quarantine", "dataset_files", "read_record", "Problem", "DamagedFile",
           "QUARANTINE"]
