"""Parquet output: one file per run, schema metadata holding model, protocol and all parameters.

Files are written atomically (a temporary name beginning with ``.`` in the target folder, then
``os.replace``), so a reader never sees a partial file and a failed write leaves nothing behind.
"""

from __future__ import annotations

import json
import os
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


def write_parquet(df: pd.DataFrame, path: str | os.PathLike, extra: dict | None = None) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.parent / f".{path.name}.{uuid.uuid4().hex}.tmp"
    try:
        pq.write_table(to_table(df, extra), tmp, compression="zstd")
        os.replace(tmp, path)
    finally:
        if tmp.exists():
            tmp.unlink()
    return path


def read_metadata(path: str | os.PathLike) -> dict:
    meta = pq.read_schema(path).metadata or {}
    return json.loads(meta[METADATA_KEY])
