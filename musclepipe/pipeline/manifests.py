"""Sweep manifests written from runs in hand and rebuilt from the summaries' records.

Above the store, the plan and the record writer (it uses all three), so that none of them
needs it: the heal of a dataset (:mod:`.repair`) calls :func:`rebuild_manifest` for a manifest
it quarantined."""

from __future__ import annotations

from pathlib import Path

import pyarrow as pa

from musclepipe.errors import MusclepipeError
from musclepipe.pipeline.expand import Run, canonical_json
from musclepipe.pipeline.io import read_metadata
from musclepipe.pipeline.store import check_data_dir


def write_manifest(data: Path, config, runs: list[Run], created: str) -> Path:
    """The manifest of a sweep whose runs are in hand (:mod:`.record`; a sweep writes its own
    as it plans its runs)."""
    from musclepipe.pipeline.plan import BLOCK
    from musclepipe.pipeline.record import RecordWriter

    check_data_dir(data)  # the first write of a sweep: a path Arrow cannot take stops it here
    rec = RecordWriter(Path(data), config, created)
    try:
        for i in range(0, len(runs), BLOCK):
            rec.add([(r.run_id, r.model, r.frequency, r.describe(), r.labels) for r in runs[i:i + BLOCK]])
        return rec.finish()
    finally:
        rec.discard()


def _sweep_contexts(data: Path):
    """The sweep contexts (name, config, config_sha256, overrides) recorded in the metadata of
    the summary files, each once: what a lost manifest is rebuilt from."""
    from musclepipe.pipeline.summaries import summary_files

    seen = set()
    for f in summary_files(data):
        try:
            sweep = read_metadata(f).get("sweep") or {}
        except (OSError, ValueError, pa.ArrowException):
            continue  # a damaged file: its context is in another one, or lost with it
        key = canonical_json(sweep)
        if sweep.get("config") and key not in seen:
            seen.add(key)
            yield sweep


def rebuild_manifest(data: Path, name: str) -> Path | None:
    """Write again the manifest ``sweeps/<name>`` (``<sweep>.<digest>.json``) that was lost or
    damaged, from the runs: the summary files record the config (path, SHA-256) and overrides of
    the sweep that wrote them; that config, unchanged on disk, expands to the same runs (their
    digest is the manifest's name).  Returns the path, or None when it cannot be rebuilt (the
    config is gone or changed: the next ``sweep`` of it writes the manifest again)."""
    from musclepipe.pipeline.chunks import now_iso
    from musclepipe.pipeline.config import load_config
    from musclepipe.pipeline.plan import Plan
    from musclepipe.pipeline.record import RUNS_SUFFIX, RecordWriter

    name = name[:-len(RUNS_SUFFIX)] + ".json" if name.endswith(RUNS_SUFFIX) else name  # a record file
    try:
        sweep_name, digest, _ = name.rsplit(".", 2)
    except ValueError:
        return None
    for ctx in _sweep_contexts(data):
        if ctx.get("name") != sweep_name or not Path(ctx["config"]).is_file():
            continue
        rec = None
        try:
            config = load_config(ctx["config"], ctx.get("overrides") or [])
            if config.source_sha256 != ctx.get("config_sha256") or config.name != sweep_name:
                continue  # edited since: its runs may be other runs
            rec = RecordWriter(Path(data), config, now_iso())
            for block in Plan.of_config(config).row_blocks():  # a block at a time, as a sweep does
                rec.add(block)
            path = rec.finish(expect=digest)
            if path is not None:
                return path
        except (MusclepipeError, OSError):
            continue
        finally:
            if rec is not None:
                rec.discard()
    return None


__all__ = ["write_manifest", "rebuild_manifest"]
