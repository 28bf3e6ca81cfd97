"""Files: the one Parquet writer and the one reader of its metadata, and atomic writes.

Every file is written to a temporary name beginning with ``.`` in its target folder, then
renamed (``os.replace``), so a reader never sees a partial file and a failed write leaves
nothing behind.  Temporary names carry the writer's host and pid, so a later sweep can remove
those of dead writers (:func:`musclepipe.pipeline.store.stale_temp_files`).

A Parquet file's provenance (model, protocol, parameters, versions, command) is one JSON
document under the schema-metadata key ``musclepipe`` (:data:`METADATA_KEY`).
"""

from __future__ import annotations

import json
import os
import socket
import uuid
from pathlib import Path

METADATA_KEY = b"musclepipe"

#: Parquet settings: zstd (level 1) on byte-stream-split floats, dictionary only for run_id.
#: Measured on a Model-4 2-s run: 1.4-1.6 MB in ~8 ms, against 2.3-2.5 MB in ~27 ms with
#: pyarrow's defaults (dictionary-encoded floats), for the same bits.
PARQUET_OPTIONS = dict(compression="zstd", compression_level=1, use_dictionary=["run_id"])

#: Host name in temporary file names, so a sweep can tell its own dead writers' leftovers.
HOST = socket.gethostname()


def temp_name(path: Path) -> Path:
    """A temporary name beside ``path`` that readers skip (leading dot) and that names its
    writer (host, pid), for :func:`musclepipe.pipeline.store.stale_temp_files`."""
    return path.parent / f".{path.name}.{HOST}.{os.getpid()}.{uuid.uuid4().hex[:12]}.tmp"


def write_atomic(path: Path, write) -> None:
    """``write(tmp_path)`` then rename onto ``path``; the temporary file never survives an error."""
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = temp_name(path)
    try:
        write(tmp)
        os.replace(tmp, path)
    finally:
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass


def write_json_atomic(path: Path, obj) -> None:
    data = (json.dumps(obj, indent=1, sort_keys=True, default=str) + "\n").encode()
    write_atomic(Path(path), lambda tmp: tmp.write_bytes(data))


def write_parquet(data, path: str | os.PathLike, metadata: dict | None = None) -> int:
    """Write a ``pyarrow.Table`` or a DataFrame to ``path`` atomically; return its size in bytes.

    A DataFrame's ``attrs["musclepipe"]`` (what ``simulate`` puts there), updated with
    ``metadata``, becomes the file's ``musclepipe`` metadata, and pandas's own schema metadata is
    left out (it would hold the attrs a second time).  A table keeps its schema metadata;
    ``metadata``, if given, replaces its ``musclepipe`` entry."""
    import pandas as pd
    import pyarrow as pa
    import pyarrow.parquet as pq

    path = Path(path)
    if isinstance(data, pd.DataFrame):
        meta = dict(data.attrs.get("musclepipe", {}))
        meta.update(metadata or {})
        table = pa.Table.from_pandas(data, preserve_index=False).replace_schema_metadata({})
        metadata = meta or None
    else:
        table = data
    if metadata is not None:
        schema_meta = dict(table.schema.metadata or {})
        schema_meta[METADATA_KEY] = json.dumps(metadata, sort_keys=True, default=str).encode()
        table = table.replace_schema_metadata(schema_meta)
    floats = [f.name for f in table.schema if pa.types.is_floating(f.type)]
    write_atomic(path, lambda tmp: pq.write_table(table, tmp, use_byte_stream_split=floats, **PARQUET_OPTIONS))
    return path.stat().st_size


def read_metadata(source) -> dict:
    """The ``musclepipe`` metadata of a Parquet file (a path), or of a table or schema read from
    one; ``{}`` when there is none."""
    schema = getattr(source, "schema", source)
    if not hasattr(schema, "metadata"):
        import pyarrow.parquet as pq

        schema = pq.read_schema(source)
    raw = (schema.metadata or {}).get(METADATA_KEY)
    return {} if raw is None else json.loads(raw)
