"""The record of a sweep's runs (its manifest), written as the runs are planned.

    DIR/sweeps/<name>.<digest>.json           the manifest: name, config, overrides, digest, ...
    DIR/sweeps/<name>.<digest>.runs.parquet   its runs (run_id, model, frequency, describe,
                                              labels), one row group per planned block, for a
                                              sweep of more than INLINE_RUNS runs

A sweep of up to :data:`INLINE_RUNS` runs keeps its runs in the manifest itself (``"runs"``,
a list: readable with any JSON tool).  A larger one streams them to a Parquet file beside it,
one row group per :data:`musclepipe.pipeline.plan.BLOCK` runs, as they are planned, and the
manifest names that file (``"record"``, ``"n_runs"``): ~25 bytes a run on disk instead of the
~170 of the JSON list, and nothing per run held in memory.  ``<digest>`` is the SHA-256 of the
sorted run ids (12 hex digits), the same whichever form holds them, so one definition of a sweep
has one manifest.  The Parquet file is written under a temporary name (a dot name, with the
writer's host and pid, so a killed writer's is removed by the next sweep), renamed once every
run is planned, and given a checksum sidecar like every Parquet file of the dataset.
"""

from __future__ import annotations

import hashlib
import json
import os
from pathlib import Path

import numpy as np

#: most runs kept in the manifest's own JSON list
INLINE_RUNS = 1_000
RUNS_SUFFIX = ".runs.parquet"
SWEEPS = "sweeps"


def digest_u64(sorted_ids: np.ndarray) -> str:
    """SHA-256 (12 hex digits) of the sorted hex run ids joined by newlines, computed a block at
    a time: :func:`musclepipe.pipeline.store.manifest_digest` of the same ids."""
    h = hashlib.sha256()
    step = 1 << 16
    for i in range(0, len(sorted_ids), step):
        text = "\n".join(f"{v:016x}" for v in sorted_ids[i:i + step].tolist())
        h.update((("\n" if i else "") + text).encode())
    return h.hexdigest()[:12]


def _schema():
    import pyarrow as pa

    return pa.schema([("run_id", pa.string()), ("model", pa.int8()), ("frequency", pa.int16()),
                      ("describe", pa.string()), ("labels", pa.string())])


class RecordWriter:
    """Collects a sweep's runs block by block (:meth:`add`), then writes its manifest
    (:meth:`finish`).  Holds 8 bytes a run (the ids, for the digest) and, for a sweep small
    enough to be inline, its list."""

    def __init__(self, data: Path, config, created: str):
        self.data, self.config, self.created = Path(data), config, created
        self.inline: list[dict] = []
        self.ids: list[np.ndarray] = []
        self.n = 0
        self._writer = None
        self._tmp: Path | None = None

    def add(self, rows, ids: np.ndarray | None = None) -> None:
        """A block of runs, as (run_id, model, frequency, describe, labels) tuples
        (:meth:`musclepipe.pipeline.plan.Plan.row_blocks`); ``ids``: theirs as uint64, if known."""
        from musclepipe.pipeline.runids import ids_u64

        self.ids.append(ids_u64([r[0] for r in rows]) if ids is None else ids)
        self.n += len(rows)
        if self._writer is None and self.n <= INLINE_RUNS:
            self.inline += rows
            return
        if self._writer is None:
            self._open()
        if self.inline:
            self._write(self.inline)
            self.inline = []
        self._write(rows)

    def _open(self) -> None:
        import pyarrow.parquet as pq

        from musclepipe.pipeline.io import PARQUET_OPTIONS, _mkdirs, temp_name

        folder = self.data / SWEEPS
        _mkdirs(folder)
        self._tmp = temp_name(folder / f"{self.config.name}{RUNS_SUFFIX}")
        opts = dict(PARQUET_OPTIONS, use_dictionary=["labels"])
        self._writer = pq.ParquetWriter(self._tmp, _schema(), **opts)

    def _write(self, rows) -> None:
        import pyarrow as pa

        from musclepipe.numerics.arrow_arrays import array  # pa.array would import pandas

        cols = list(zip(*rows))
        sch = _schema()
        values = [*cols[:4], ["; ".join(x) for x in cols[4]]]
        self._writer.write_table(pa.Table.from_arrays([array(v, f.type) for v, f in zip(values, sch)], schema=sch))

    def discard(self) -> None:
        if self._writer is not None:
            self._writer.close()
            self._writer = None
        if self._tmp is not None:
            self._tmp.unlink(missing_ok=True)
            self._tmp = None

    def finish(self, expect: str | None = None) -> Path | None:
        """Write the manifest (and move the runs' file into place); its path.  An existing sound
        manifest of the same digest is kept as it is.  ``expect``: write nothing (and return
        None) unless the runs' digest is this one (a manifest rebuilt under its old name)."""
        from musclepipe.pipeline.integrity import check_file
        from musclepipe.pipeline.io import write_json_atomic
        from musclepipe.pipeline.jsonfiles import seal

        ids = np.concatenate(self.ids) if self.ids else np.zeros(0, dtype=np.uint64)
        self.ids = []  # the blocks' ids: no longer held while the sweep runs
        ids.sort()
        digest = digest_u64(ids)
        del ids
        if expect is not None and digest != expect:
            self.discard()
            return None
        base = self.data / SWEEPS / f"{self.config.name}.{digest}"
        path = base.with_name(base.name + ".json")
        runs_file = base.with_name(base.name + RUNS_SUFFIX)
        sound = path.exists() and check_file(path) is None
        if sound and self._writer is not None:
            sound = runs_file.exists() and check_file(runs_file) is None
        if sound:
            self.discard()
            return path
        doc = {"name": self.config.name, "description": self.config.description,
               "config": None if self.config.path is None else str(Path(self.config.path).resolve()),
               "config_sha256": self.config.source_sha256, "overrides": list(self.config.overrides),
               "created": self.created, "digest": digest, "n_runs": self.n}
        if self._writer is None:
            doc["runs"] = [{"run_id": i, "path": f"runs/model={m}/frequency={f}/{i}.parquet", "describe": d,
                            "labels": list(labels)} for i, m, f, d, labels in self.inline]
        else:
            self._writer.close()
            self._writer = None
            _place(self._tmp, runs_file)
            self._tmp = None
            doc["record"] = runs_file.name
        write_json_atomic(path, seal(doc))  # sealed: a manifest edited by hand is found and rebuilt
        return path


def _place(tmp: Path, path: Path) -> None:
    """fsync, rename onto ``path``, fsync the folder, then the checksum sidecar (as
    :func:`musclepipe.pipeline.io.write_checked` does for a file built in memory)."""
    from musclepipe.pipeline.io import _fsync_dir, sidecar_path, write_bytes_atomic

    h = hashlib.sha256()
    with open(tmp, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
        os.fsync(f.fileno())
    size = tmp.stat().st_size
    os.replace(tmp, path)
    _fsync_dir(path.parent)
    record = {"file": path.name, "size": size, "sha256": h.hexdigest()}
    write_bytes_atomic(sidecar_path(path), (json.dumps(record, sort_keys=True) + "\n").encode())


def manifest_ids(data: Path, manifest: dict) -> np.ndarray:
    """The run ids (uint64, in the sweep's order) of a manifest read by
    :func:`musclepipe.pipeline.store.read_manifests`."""
    from musclepipe.pipeline.runids import arrow_u64, ids_u64

    if "record" not in manifest:
        return ids_u64([r["run_id"] for r in manifest.get("runs", [])])
    import pyarrow.parquet as pq

    path = Path(data) / SWEEPS / manifest["record"]
    return arrow_u64(pq.read_table(path, columns=["run_id"], page_checksum_verification=True).column("run_id"))


def manifest_runs(data: Path, manifest: dict, mask: np.ndarray | None = None) -> list[dict]:
    """The runs of a manifest as dicts (run_id, path, describe, labels); with ``mask`` (one bool
    per run, in order) only those where it is true."""
    if "record" not in manifest:
        runs = manifest.get("runs", [])
        return runs if mask is None else [r for r, keep in zip(runs, mask) if keep]
    import pyarrow.parquet as pq

    t = pq.read_table(Path(data) / SWEEPS / manifest["record"], page_checksum_verification=True)
    if mask is not None:
        t = t.filter(mask)
    return [{"run_id": r["run_id"], "path": f"runs/model={r['model']}/frequency={r['frequency']}/{r['run_id']}.parquet",
             "describe": r["describe"], "labels": [x for x in r["labels"].split("; ") if x]} for r in t.to_pylist()]


__all__ = ["RecordWriter", "INLINE_RUNS", "digest_u64", "manifest_ids", "manifest_runs"]
