"""Parquet output: one file per run, schema metadata holding model, protocol and all parameters.

Files are written atomically (a temporary name beginning with ``.`` in the target folder, then
``os.replace``), so a reader never sees a partial file and a failed write leaves nothing behind.
"""

from __future__ import annotations

import json
import os
import socket
import uuid
from pathlib import Path

import pandas as pd
import pyarrow as pa
import pyarrow.parquet as pq

METADATA_KEY = b"musclepipe"


def to_table(df: pd.DataFrame, extra: dict | None = None) -> pa.Table:
    table = pa.Table.from_pandas(df, preserve_index=False)
    meta = dict(df.attrs.get("musclepipe", {}))
    meta.update(extra or {})
    schema_meta = dict(table.schema.metadata or {})
    schema_meta.pop(b"pandas", None)  # attrs would be duplicated there
    schema_meta[METADATA_KEY] = json.dumps(meta, sort_keys=True).encode()
    return table.replace_schema_metadata(schema_meta)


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


def write_parquet(df: pd.DataFrame, path: str | os.PathLike, extra: dict | None = None) -> Path:
    path = Path(path)
    write_atomic(path, lambda tmp: pq.write_table(to_table(df, extra), tmp, compression="zstd"))
    return path


def read_metadata(path: str | os.PathLike) -> dict:
    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta[METADATA_KEY])
