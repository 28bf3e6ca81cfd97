"""Writing a recording (:func:`write_recording`, whole file or none) and reading its samples
back (:func:`read_back`)."""

from __future__ import annotations

import itertools
import json
import os
import uuid
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pandas as pd

from musclepipe.analysis.recording.layout import (
    DEFAULT_GROUPS,
    GROUPS,
    ROOT,
    RUN_COLORS,
    TIMELINE,
    RecordingError,
    RunLayout,
    blueprint,
    describe,
    recorded_signals,
    send_styles,
    signal_path,
    signal_ranges,
)
from musclepipe.numerics.quantities import hold_end
from musclepipe.pipeline.io import temp_name


def _time_column(df: pd.DataFrame, rows: slice):
    import rerun as rr

    if "time_s" not in df.columns:
        raise RecordingError("a frame has no time_s column (not a simulate()/load_run() frame)")
    t = np.asarray(df["time_s"].to_numpy()[rows], dtype=np.float64)
    ns = np.rint(t * 1e9).astype(np.int64)  # rerun's own float conversion truncates (0.0003 s -> 299999 ns)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def _frames(frames) -> tuple[Iterable[pd.DataFrame], bool]:
    """The frames, still one at a time, and whether there are several (the first two read ahead)."""
    if isinstance(frames, pd.DataFrame):
        return [frames], False
    it = iter(frames)
    head = list(itertools.islice(it, 2))
    return itertools.chain(head, it), len(head) > 1


def write_recording(frames: Iterable[pd.DataFrame] | pd.DataFrame, path: str | os.PathLike, *,
                    application_id: str = "musclepipe", groups: Sequence[str] = DEFAULT_GROUPS,
                    every: int = 1, recording_name: str | None = None) -> Path:
    """Write one ``.rrd`` holding every run of ``frames`` (DataFrames of :func:`simulate` or
    :func:`~musclepipe.pipeline.load_run`, consumed one at a time) and its blueprint; return the path.

    groups: which scopes to record (:data:`GROUPS`; "energy" is off by default); every: keep
    every n-th sample (1: all, bit for bit).  The file appears whole or not at all (written to a
    temporary name beside it, then renamed).  Raises :class:`RecordingError` for no frames, a
    frame without ``time_s``, an unknown group or an unwritable path.
    """
    import rerun as rr

    path = Path(path)
    bad = [g for g in groups if g not in GROUPS]
    if bad:
        raise RecordingError(f"unknown recording group {bad[0]!r}; one of {', '.join(GROUPS)}")
    if isinstance(every, bool) or not isinstance(every, (int, np.integer)) or every < 1:
        raise RecordingError(f"every {every!r} is not a positive integer")
    if path.exists() and path.is_dir():
        raise RecordingError(f"{str(path)!r} is a directory")
    rows = slice(None, None, int(every))
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise RecordingError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    tmp = temp_name(path)
    rec = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
    if not rr.is_enabled(recording=rec):
        raise RecordingError(f"cannot write {str(path)!r}: rerun logging is turned off "
                             f"(RERUN={os.environ.get('RERUN')})")
    runs: list[RunLayout] = []
    try:
        try:
            rec.save(tmp)
        except RuntimeError as exc:  # the SDK's "Failed to create file: <reason>, path: <tmp>"
            raise RecordingError(f"cannot write {str(path)!r}: {str(exc).split(', path:')[0]}") from None
        used: set[str] = set()
        per_model: dict[int | None, int] = {}  # runs of each model so far: the next run's colour
        frames, several = _frames(frames)
        for i, df in enumerate(frames):
            meta = dict(df.attrs.get("musclepipe") or {})
            name, label, short, model = describe(meta, i)
            if name in used:
                suffix = str(meta.get("run_id") or "")[:8] or str(i)
                name = f"{name}_{suffix}"
                while name in used:
                    name = f"{name}_{i}"
            used.add(name)
            run = RunLayout(name, label, short, model, recorded_signals(df, model, groups), split=several,
                            color=RUN_COLORS[per_model.get(model, 0) % len(RUN_COLORS)])
            per_model[model] = per_model.get(model, 0) + 1
            run.ranges = signal_ranges(df, run.groups, rows)
            runs.append(run)
            base = f"{ROOT}/{name}"
            info = {k: v for k, v in meta.items() if k in ("run_id", "model", "frequency_hz", "load_N")}
            rec.log(base, rr.AnyValues(label=label, musclepipe=json.dumps(meta, sort_keys=True, default=str),
                                       **{k: [v] for k, v in info.items()}), static=True)
            if not run.groups:
                continue
            times = _time_column(df, rows)
            for group, sigs in run.groups.items():
                values = np.column_stack([np.asarray(df[s.column].to_numpy()[rows], dtype=np.float64)
                                          for s in sigs])
                if several:  # an entity per signal: styled per run, overlaid without blueprint overrides
                    for j, s in enumerate(sigs):
                        rec.send_columns(signal_path(run, s), indexes=[times],
                                         columns=rr.Scalars.columns(scalars=values[:, j]))
                else:
                    rec.send_columns(f"{base}/{group}", indexes=[times], columns=rr.Scalars.columns(scalars=values))
            release = hold_end(meta)
            if release is not None and "total_length_mm" in df.columns:  # Model 9: a marker where it is let go
                t = df["time_s"].to_numpy()
                i = min(int(np.searchsorted(t, release)), len(t) - 1)
                run.release_s = float(t[i])
                # sent as a column on sim_time alone: rec.log would add a second timeline
                # (log_time) that the viewer offers but nothing else in the recording has
                at = rr.TimeColumn(TIMELINE, duration=np.array([int(round(t[i] * 1e9))], dtype="timedelta64[ns]"))
                rec.send_columns(f"{base}/release", indexes=[at],
                                 columns=rr.Scalars.columns(scalars=[float(df["total_length_mm"].iloc[i])]))
        if not runs:
            raise RecordingError("no runs to record")
        send_styles(rec, runs)
        rec.send_recording_name(recording_name or (runs[0].label if len(runs) == 1 else f"{len(runs)} runs"))
        rec.send_blueprint(blueprint(runs), make_active=True, make_default=True)
        rec.flush()
        rec.disconnect()  # drops the file sink: footer written, file closed
        os.replace(tmp, path)
    except OSError as exc:
        raise RecordingError(f"cannot write {str(path)!r}: {exc.strerror or exc}") from None
    finally:
        try:
            rec.disconnect()
        except Exception:  # noqa: BLE001 - already failing or already disconnected
            pass
        try:
            tmp.unlink()
        except FileNotFoundError:
            pass
    return path


# ----------------------------------------------------------------------------- reading


def read_back(path: str | os.PathLike, *, with_time: bool = False) -> dict:
    """Entity path -> the samples of its ``Scalars`` (float64, shape rows x series, in time order)
    for every entity of the recording; with ``with_time``, entity path -> (sim_time in int64 ns,
    samples).  Uses :class:`rerun.chunk.RrdReader` (reads the first recording store)."""
    from rerun.chunk import RrdReader

    path = Path(path)
    if not path.is_file():
        raise RecordingError(f"no recording at {str(path)!r}")
    parts: dict[str, list[tuple[np.ndarray, np.ndarray]]] = {}
    store = RrdReader(path).stream().collect()
    for ch in store.stream():
        if ch.is_static:
            continue
        rb = ch.to_record_batch()
        names = rb.schema.names
        if "Scalars:scalars" not in names or TIMELINE not in names:
            continue
        col = rb.column(names.index("Scalars:scalars"))
        n = len(col)
        flat = col.flatten().to_numpy(zero_copy_only=False)
        k = len(flat) // n if n else 0
        if k * n != len(flat):
            raise RecordingError(f"{ch.entity_path}: rows hold different numbers of series")
        t = rb.column(names.index(TIMELINE)).cast("int64").to_numpy()
        parts.setdefault(ch.entity_path, []).append((t, flat.reshape(n, k)))
    out = {}
    for entity, chunks in parts.items():
        t = np.concatenate([c[0] for c in chunks])
        v = np.concatenate([c[1] for c in chunks])
        order = np.argsort(t, kind="stable")
        out[entity] = (t[order], v[order]) if with_time else v[order]
    return out
