"""Files: the one Parquet writer and the one reader of its metadata, and atomic writes.

Every file is written (:func:`write_atomic`; several at once: :func:`write_outputs`) to a
temporary name beginning with ``.`` in its target folder, fsynced, renamed (``os.replace``), and
its folder fsynced, so a reader never sees a partial file, a failed
write leaves nothing behind, and a power cut after the rename keeps the whole file (without the
fsyncs the rename may reach the disk before the data: a renamed file of zeros or a short one).
Temporary names carry the writer's host and pid, so a later sweep can remove those of dead
writers (:func:`musclepipe.pipeline.store.stale_temp_files`).  A failure raises
:class:`WriteFailed` (an ``OSError`` naming the final path and the operation).

Parquet files carry page checksums (CRC-32 of every page, checked by :func:`read_table`), and
each has a sidecar ``.<name>.sha256`` (size and SHA-256 of the whole file) written with it, for
:mod:`musclepipe.pipeline.integrity`.

A Parquet file's provenance (model, protocol, parameters, versions, command) is one JSON
document under the schema-metadata key ``musclepipe`` (:data:`METADATA_KEY`).
"""

from __future__ import annotations

import hashlib
import json
import os
import socket
import uuid
from pathlib import Path
from typing import Callable, Mapping

METADATA_KEY = b"musclepipe"

#: Parquet settings: zstd (level 1) on byte-stream-split floats, dictionary only for run_id.
#: Measured on a Model-4 2-s run: 1.4-1.6 MB in ~8 ms, against 2.3-2.5 MB in ~27 ms with
#: pyarrow's defaults (dictionary-encoded floats), for the same bits.
#: Page checksums: a flipped byte inside a data page is an error on read, not a changed sample.
PARQUET_OPTIONS = dict(compression="zstd", compression_level=1, use_dictionary=["run_id"],
                       write_page_checksum=True)

#: Host name in temporary file names, so a sweep can tell its own dead writers' leftovers.
HOST = socket.gethostname()


def temp_name(path: Path) -> Path:
    """A temporary name beside ``path`` that readers skip (leading dot) and that names its
    writer (host, pid), for :func:`musclepipe.pipeline.store.stale_temp_files`."""
    return path.parent / f".{path.name}.{HOST}.{os.getpid()}.{uuid.uuid4().hex[:12]}.tmp"


class WriteFailed(OSError):
    """Writing ``path`` failed at ``op`` (create, write, fsync, rename); nothing was left behind.
    ``str()`` is one line: ``cannot write PATH (OP): REASON``."""

    def __init__(self, path: Path, op: str, exc: OSError):
        super().__init__(exc.errno, exc.strerror or str(exc), str(path))
        self.path, self.op = Path(path), op

    def __str__(self) -> str:
        return f"cannot write {str(self.path)!r} ({self.op}): {self.strerror}"

    def __reduce__(self):  # to and from worker processes (OSError's own pickling would call
        # __init__ with errno, strerror, filename)
        return _write_failed, (str(self.path), self.op, self.errno, self.strerror)


def _write_failed(path, op, errno, strerror):
    return WriteFailed(Path(path), op, OSError(errno, strerror))


def _fsync_dir(path: Path) -> None:
    fd = os.open(path, os.O_RDONLY)
    try:
        os.fsync(fd)
    finally:
        os.close(fd)


def _mkdirs(folder: Path) -> None:
    """``mkdir -p`` that fsyncs the parent of each folder it creates (a new folder's entry is
    data of its parent)."""
    missing = []
    while not folder.is_dir():
        missing.append(folder)
        folder = folder.parent
    for d in reversed(missing):
        try:
            d.mkdir()
        except FileExistsError:
            continue  # another writer made it
        _fsync_dir(d.parent)


def write_atomic(path: Path, write) -> None:
    """``write(tmp_path)``, fsync, rename onto ``path``, fsync its folder; the temporary file
    never survives an error, which is raised as :class:`WriteFailed`."""
    path = Path(path)
    write_outputs(path.parent, {path.name: write})


def write_outputs(out_dir: str | os.PathLike, writers: Mapping[str, Callable[[Path], object]]) -> list[Path]:
    """Every file of ``writers`` (file name -> ``write(tmp_path)``) into ``out_dir``, made if
    missing; return their paths.  Each is written to a temporary name and fsynced, and only when
    all are written are they renamed into place and the folder fsynced: a writer that fails
    leaves every file already in ``out_dir`` as it was, and no temporary file.  An ``OSError``
    is raised as :class:`WriteFailed` naming the file; a writer's other errors pass unchanged."""
    out = Path(out_dir)
    paths = [out / name for name in writers]
    temps: dict[Path, Path] = {}
    folders = list(dict.fromkeys([out, *(p.parent for p in paths)]))  # a name may hold a subfolder
    path, op = (paths[0] if paths else out), "create folder"
    try:
        for folder in folders:
            _mkdirs(folder)
        for path, write in zip(paths, writers.values()):
            op = "write"
            temps[path] = tmp = temp_name(path)
            write(tmp)
            op = "fsync"
            fd = os.open(tmp, os.O_RDONLY)
            try:
                os.fsync(fd)
            finally:
                os.close(fd)
        op = "rename"
        for path in paths:
            os.replace(temps[path], path)
            del temps[path]
        op = "fsync folder"
        for folder in folders:
            _fsync_dir(folder)
    except WriteFailed:
        raise
    except OSError as exc:
        raise WriteFailed(path, op, exc) from exc
    finally:
        for tmp in temps.values():
            try:
                tmp.unlink()
            except OSError:  # not there (never made; on a read-only disk, EROFS), or not
                pass  # removable now: a later sweep removes a dead writer's temporary file
    return paths


def write_bytes_atomic(path: Path, data) -> None:
    """``data``: bytes or any buffer."""
    write_atomic(Path(path), lambda tmp: tmp.write_bytes(data))


def write_json_atomic(path: Path, obj) -> None:
    write_bytes_atomic(path, (json.dumps(obj, indent=1, sort_keys=True, default=str) + "\n").encode())


def sidecar_path(path: Path) -> Path:
    """Where the size and SHA-256 of ``path`` are kept: ``.<name>.sha256`` beside it (a leading
    dot: invisible to ``pyarrow.dataset`` and to the run listing)."""
    path = Path(path)
    return path.parent / f".{path.name}.sha256"


def write_checked(path: Path, data) -> int:
    """Write ``data`` to ``path`` atomically, then its sidecar (size, SHA-256); return the size.
    The sidecar is written after the file, so a crash between them leaves a file without a
    sidecar (checked by its Parquet footer and page checksums only), never a sidecar that
    describes a file that was not written."""
    path = Path(path)
    record = {"file": path.name, "size": len(data), "sha256": hashlib.sha256(data).hexdigest()}
    write_bytes_atomic(path, data)
    write_bytes_atomic(sidecar_path(path), (json.dumps(record, sort_keys=True) + "\n").encode())
    return len(data)


def write_parquet(data, path: str | os.PathLike, metadata: dict | None = None, *, sidecar: bool = True) -> int:
    """Write a ``pyarrow.Table`` or a DataFrame to ``path`` atomically; return its size in bytes.

    ``sidecar``: also record its size and SHA-256 beside it (:func:`write_checked`), as every
    file of a dataset has for ``musclepipe verify``; a user's own file (``run --out``) is written
    without one and carries only the Parquet page checksums.

    A DataFrame's ``attrs["musclepipe"]`` (what ``simulate`` puts there), updated with
    ``metadata``, becomes the file's ``musclepipe`` metadata, and pandas's own schema metadata is
    left out (it would hold the attrs a second time).  A table keeps its schema metadata;
    ``metadata``, if given, replaces its ``musclepipe`` entry."""
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    if not isinstance(data, pa.Table):  # a DataFrame (a table's writer never loads pandas)
        meta = dict(data.attrs.get("musclepipe", {}))
        meta.update(metadata or {})
        table = pa.Table.from_pandas(data, preserve_index=False).replace_schema_metadata({})
        metadata = meta or None
    else:
        table = data
    if metadata is not None:
        schema_meta = dict(table.schema.metadata or {})
        schema_meta[METADATA_KEY] = encode_metadata(metadata)
        table = table.replace_schema_metadata(schema_meta)
    sink = pa.BufferOutputStream()  # in memory first: hashed there, not read back from the disk
    pq.write_table(table, sink, **writer_options(table.schema))
    if not sidecar:
        buf = memoryview(sink.getvalue())
        write_bytes_atomic(path, buf)
        return len(buf)
    return write_checked(path, memoryview(sink.getvalue()))


def encode_metadata(metadata: dict) -> bytes:
    """The ``musclepipe`` schema-metadata value of a file: its provenance as JSON."""
    return json.dumps(metadata, sort_keys=True, default=str).encode()


def writer_options(schema) -> dict:
    """The Parquet writer's settings for a table of ``schema`` (:data:`PARQUET_OPTIONS`, with
    byte-stream-split floats): ``pyarrow.parquet.write_table`` and ``ParquetWriter`` take them."""
    import pyarrow as pa

    return dict(use_byte_stream_split=[f.name for f in schema if pa.types.is_floating(f.type)], **PARQUET_OPTIONS)


def read_table(path, **kwargs):
    """``pyarrow.parquet.read_table`` with every page's checksum verified (a damaged page raises
    ``OSError``/``ArrowInvalid`` instead of reading back a changed sample)."""
    import pyarrow.parquet as pq

    return pq.read_table(path, page_checksum_verification=True, **kwargs)


def read_metadata(source) -> dict:
    """The ``musclepipe`` metadata of a Parquet file (a path), or of a table or schema read from
    one; ``{}`` when there is none."""
    schema = getattr(source, "schema", source)
    if not hasattr(schema, "metadata"):
        import pyarrow.parquet as pq

        schema = pq.read_schema(source)
    raw = (schema.metadata or {}).get(METADATA_KEY)
    return {} if raw is None else json.loads(raw)


def save_figure(fig, path: str | os.PathLike, **savefig_kwargs) -> Path:
    """``fig.savefig(path)`` written atomically (:func:`write_atomic`): a full or read-only disk
    leaves no half-written image and no temporary file, and raises :class:`WriteFailed`.  The
    format is the suffix of ``path`` (the temporary name ends in ``.tmp``)."""
    path = Path(path)
    fmt = savefig_kwargs.pop("format", path.suffix.lstrip(".") or None)
    write_atomic(path, lambda tmp: fig.savefig(tmp, format=fmt, **savefig_kwargs))
    return path


def write_csv_atomic(frame, path: str | os.PathLike, **to_csv_kwargs) -> Path:
    """``frame.to_csv(path)`` written atomically (:func:`write_atomic`)."""
    path = Path(path)
    write_atomic(path, lambda tmp: frame.to_csv(tmp, **to_csv_kwargs))
    return path
