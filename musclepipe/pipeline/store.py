"""The data directory of sweeps, and reading it back.

    DIR/runs/model=M/frequency=F/<run_id>.parquet   one file per complete run (hive partitions)
    DIR/failed/<run_id>.json                         a run that failed, with its error
    DIR/sweeps/<name>.<digest>.json                  one manifest per sweep definition (its runs)

Every file is written atomically by :mod:`.io` (a ``.``-name in the target folder, then a
rename), so a reader (and ``pyarrow.dataset``, which skips names starting with ``.`` or ``_``)
sees either the whole file or nothing, whenever the writer is killed; this module finds and
removes the temporary files of dead writers.  A file under ``runs/`` that passes the cheap
check of :func:`musclepipe.pipeline.integrity.check_file` *is* the run being complete; a
damaged one is not (:func:`musclepipe.pipeline.repair.heal` moves it to ``DIR/quarantine``).
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pyarrow as pa

from musclepipe.errors import InputError
from musclepipe.pipeline.expand import Run, canonical_json
from musclepipe.pipeline.integrity import DamagedFile, check_file
from musclepipe.pipeline.jsonfiles import read_manifest
from musclepipe.pipeline.io import HOST, read_metadata, read_table, write_json_atomic

RUNS, FAILED, SWEEPS = "runs", "failed", "sweeps"

#: hive partition schema of DIR/runs (pass it when reading, so the keys come back as integers)
PARTITIONING_SCHEMA = pa.schema([("model", pa.int32()), ("frequency", pa.int32())])


def check_data_dir(data: str | os.PathLike, option: str = "--data") -> Path:
    """``data`` as a Path, or a one-line :class:`InputError` when its name is not UTF-8: Arrow
    (every Parquet read and the dataset scans) takes text paths, so a byte that is not UTF-8
    (``$'/tmp/x\\xff'``) would make every run fail as it is written.  Refused before any work."""
    path = Path(os.fsdecode(data))
    try:
        str(path).encode("utf-8")
    except UnicodeEncodeError:
        raise InputError(f"{option} {str(path)!r}: the data directory's path must be UTF-8 "
                         f"(Parquet and Arrow take text paths); rename it") from None
    return path


def runs_dir(data: Path) -> Path:
    return Path(data) / RUNS


def run_path(data: Path, run: Run) -> Path:
    return Path(data) / RUNS / run.relpath


def failure_path(data: Path, run_id: str) -> Path:
    return Path(data) / FAILED / f"{run_id}.json"


# ----------------------------------------------------------------------------- a run's table


def run_table(df, run: Run) -> pa.Table:
    """The Arrow table of one run: run_id, load_N, then the simulator's columns (as the output
    options say: every n-th sample, float32, a column subset).  Its provenance goes into the
    file's metadata when :func:`~musclepipe.pipeline.io.write_parquet` writes it."""
    out = run.output
    n = len(df)
    sel = slice(None, None, out.every)
    n_out = len(range(0, n, out.every))
    names = list(df.columns) if out.columns is None else [c for c in df.columns if c in out.columns]
    cols = {
        # dictionary-typed: a reader of many runs gets one small integer per row, not a string
        "run_id": pa.DictionaryArray.from_arrays(pa.array(np.zeros(n_out, dtype=np.int32)),
                                                 pa.array([run.run_id])),
        "load_N": pa.array(np.full(n_out, run.load)),
    }
    for c in names:
        a = df[c].to_numpy()[sel]
        if out.precision == "float32" and a.dtype == np.float64 and c != "time_s":
            a = a.astype(np.float32)
        cols[c] = pa.array(np.ascontiguousarray(a))
    return pa.table(cols)


# ----------------------------------------------------------------------------- what is there


def complete_ids(data: Path, check: bool = True) -> dict[str, Path]:
    """run_id -> file for every complete run (temporary files are not runs; with ``check``, a
    truncated, zero-byte or garbage file is not either: the cheap check of
    :func:`~musclepipe.pipeline.integrity.check_file`)."""
    out: dict[str, Path] = {}
    root = runs_dir(data)
    if not root.is_dir():
        return out
    for mdir in os.scandir(root):
        if not (mdir.is_dir() and mdir.name.startswith("model=")):
            continue
        for fdir in os.scandir(mdir.path):
            if not (fdir.is_dir() and fdir.name.startswith("frequency=")):
                continue
            for f in os.scandir(fdir.path):
                if f.name.endswith(".parquet") and not f.name.startswith((".", "_")):
                    if not check or check_file(f.path) is None:
                        out[f.name[:-8]] = Path(f.path)
    return out


def failed_ids(data: Path) -> dict[str, Path]:
    root = Path(data) / FAILED
    if not root.is_dir():
        return {}
    return {f.name[:-5]: Path(f.path) for f in os.scandir(root)
            if f.name.endswith(".json") and not f.name.startswith(".")}


def read_failure(path: Path) -> dict:
    from musclepipe.pipeline.jsonfiles import load_json

    try:
        rec = load_json(Path(path).read_bytes(), "a failure record")  # depth-bounded
    except (OSError, ValueError):
        rec = None
    return rec if isinstance(rec, dict) else {"error": "unreadable failure record"}


def _temp_files(data: Path):
    for sub in (RUNS, FAILED, SWEEPS, "summary", "processed", "quarantine"):  # summary: pipeline.summaries.SUMMARY
        root = Path(data) / sub
        if root.is_dir():
            for dirpath, _, files in os.walk(root):
                for name in files:
                    if name.startswith(".") and name.endswith(".tmp"):
                        yield Path(dirpath) / name


def _writer_alive(name: str) -> bool:
    """From ``.<final>.<host>.<pid>.<uuid>.tmp``: is that writer (on this host) still running?"""
    try:
        prefix, pid_s, _, _ = name.rsplit(".", 3)
        pid = int(pid_s)
    except ValueError:
        return True  # not ours: leave it
    if not prefix.endswith("." + HOST):
        return True  # another machine's writer (or not ours): cannot tell
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    try:  # a zombie (killed, not yet reaped) is dead too
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[0] != "Z"
    except (OSError, IndexError):
        return True


def stale_temp_files(data: Path) -> list[Path]:
    return [p for p in _temp_files(data) if not _writer_alive(p.name)]


def remove_stale_temp_files(data: Path) -> int:
    n = 0
    for p in stale_temp_files(data):
        try:
            p.unlink()
            n += 1
        except FileNotFoundError:
            pass
    return n


# ----------------------------------------------------------------------------- manifests


def manifest_digest(run_ids) -> str:
    import hashlib

    return hashlib.sha256("\n".join(sorted(run_ids)).encode()).hexdigest()[:12]


def read_manifests(data: Path) -> list[dict]:
    root = Path(data) / SWEEPS
    out = []
    if root.is_dir():
        for f in sorted(root.glob("*.json")):
            if f.name.startswith("."):
                continue
            m = read_manifest(f)  # depth-bounded, checked against its schema and seal
            if m is None:
                continue  # not a sound manifest (heal moves it to the quarantine and rebuilds it)
            m["_file"] = f.name
            out.append(m)
    return sorted(out, key=lambda m: (m.get("name", ""), m.get("created", "")))


# ----------------------------------------------------------------------------- what a derived file read


def complete_state(data: Path) -> tuple[set[str], str]:
    """The complete runs of DIR (summarised, and traced where the sweep that summarised them
    keeps traces: what ``status`` and ``sweep`` count) and a digest of that state: the sorted
    complete run ids, and each summary file's name with the SHA-256 recorded when it was
    written (its size and mtime where it has no sidecar).  A derived file (``processed/points.parquet``)
    records the digest of the state it was made from; a reader recomputes it and refuses the file
    when it differs (runs removed, recomputed, added, a damaged file quarantined), as a build tool
    rebuilds a target whose inputs changed."""
    import hashlib

    from musclepipe.pipeline.integrity import read_record
    from musclepipe.pipeline.summaries import summary_files, summary_index, traced_by_sweep

    index = summary_index(data)  # unreadable summary files are left out: their runs are not complete
    summarised = {i for ids in index.values() for i in ids}
    done = summarised - (traced_by_sweep(data) - set(complete_ids(data))) if summarised else set()
    lines = []
    for f in summary_files(data):
        if str(f) not in index:
            continue
        rec = read_record(f)
        if rec is None:
            st = f.stat()
            lines.append(f"{f.name} {st.st_size} {st.st_mtime_ns}")
        else:
            lines.append(f"{f.name} {rec['size']} {rec['sha256']}")
    lines += sorted(done)
    return done, hashlib.sha256("\n".join(lines).encode()).hexdigest()


# ----------------------------------------------------------------------------- reading


def dataset(data: Path):
    """All complete runs as one ``pyarrow.dataset`` (model and frequency as int32 columns),
    every page's checksum verified as it is read."""
    import pyarrow.dataset as ds

    fmt = ds.ParquetFileFormat(default_fragment_scan_options=ds.ParquetFragmentScanOptions(
        page_checksum_verification=True))
    part = ds.partitioning(PARTITIONING_SCHEMA, flavor="hive")
    files = sorted(str(p) for p in complete_ids(data).values())  # a damaged file is left out
    if not files:
        return ds.dataset(runs_dir(data), format=fmt, partitioning=part)
    return ds.dataset(files, format=fmt, partitioning=part, partition_base_dir=str(runs_dir(data)))


def load_run(data: Path, run_id: str):
    """One run as a DataFrame, with ``df.attrs["musclepipe"]`` as ``simulate`` gives it
    (so :func:`musclepipe.saturation_point` and friends work on it)."""
    files = complete_ids(data, check=False)
    if run_id not in files:
        raise KeyError(f"no complete run {run_id!r} in {data}")
    problem = check_file(files[run_id])
    if problem is not None:
        raise DamagedFile(files[run_id], problem)
    table = read_table(files[run_id])
    df = table.to_pandas()
    df.attrs["musclepipe"] = read_metadata(table)
    return df


def runs_index(data: Path):
    """One row per complete run: run_id, model, frequency, load, duration, protocol, the
    parameter overrides and the file (read from each file's metadata)."""
    import pandas as pd

    rows = []
    for run_id, path in sorted(complete_ids(data).items()):
        m = read_metadata(path)
        cfg = m["run"]
        row = {"run_id": run_id, "model": cfg["model"], "frequency_hz": cfg["frequency_hz"],
               "load_N": cfg["load_N"], "duration_s": cfg["duration_s"], **cfg["protocol"],
               "substeps": cfg["substeps"]}
        row.update({f"set.{k}": v for k, v in (m.get("overrides") or {}).items()})
        row["path"] = str(path)
        rows.append(row)
    return pd.DataFrame(rows)


__all__ = ["dataset", "load_run", "runs_index", "complete_ids", "complete_state", "failed_ids", "read_manifests",
           "canonical_json", "run_table", "write_json_atomic"]
