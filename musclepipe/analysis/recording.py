"""Rerun recordings (``.rrd``) of runs, with a blueprint laid out like the thesis's scopes.

    write_recording(frames, "runs.rrd")    # one DataFrame of simulate()/load_run(), or many
    view("runs.rrd")                       # opens the Rerun viewer on it
    read_back("runs.rrd")                  # entity path -> samples, for tests

Layout of a recording.  Each run gets an entity prefix named from its ``attrs["musclepipe"]``
(``/runs/m4_f100_ef5``, ``/runs/m1_f100_ef0_twitch_pe_damping500``; a name two runs would share
gets the run_id's first 8 characters, or a counter, appended).  Under it, one entity per scope,
each holding the scope's signals as one multi-series ``Scalars`` column on the ``sim_time``
timeline (a duration, in ns: ``round(time_s * 1e9)``), like a Simulink Mux feeding a Scope::

    /runs/<run>/forces            SE force, left SE force, CE force, spindle force       N
    /runs/<run>/lengths           total length, CE length, spindle SE length             mm
    /runs/<run>/velocities        CE velocity, CE velocity filtered                      cm/s
    /runs/<run>/spindle_velocity  spindle SE velocity filtered (the Ia input)            mm/s
    /runs/<run>/ia                Ia firing rate, stimulus frequency                     Hz
    /runs/<run>/factors           fv and fl factors                                      -
    /runs/<run>/energy            CE work, load work, dissipated, stored (groups= only)  J

A signal is recorded only where the run has it: spindle signals and the Ia rate for models with a
spindle, fv/fl factors for models with those relations, never an all-NaN column (and only columns
the frame has: a sweep's ``output.columns`` may have dropped some).  Series names and colours are
logged once per entity (static).  Values are stored as float64 (rerun's ``Scalar`` type), so a
float64 frame comes back bit for bit and a float32 one (``precision = "float32"`` sweeps) widened
exactly.  Sending a scope's samples shares one time column and one row-id column among its
signals, which keeps the file at about twice the size of the sweep store's Parquet (per-signal
entities: three times): a 2-s Model 4 run is 2.9 MB, written in ~20 ms.

The blueprint: one run -> a 2-column grid of time-series views (Forces, Lengths, CE velocity,
spindle SE velocity, Ia, fv/fl), one per scope the run has, on the ``sim_time`` timeline.
Several runs -> tabs: per model (in model order), the same grid with that model's runs overlaid
(each run a lighter shade of its signals' colours, named in the series names), then, for up to
:data:`MAX_RUN_TABS` runs, one tab per run.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import uuid
from dataclasses import dataclass, field
from pathlib import Path
from typing import Iterable, Sequence

import numpy as np
import pandas as pd

from musclepipe.errors import InputError
from musclepipe.model.catalogue import get_model
from musclepipe.pipeline.io import temp_name

TIMELINE = "sim_time"
ROOT = "/runs"

#: Scopes in blueprint order: entity name -> view title.  "energy" is recorded only on request.
GROUPS = {
    "forces": "Forces (N)",
    "lengths": "Lengths (mm)",
    "velocities": "CE velocity (cm/s)",
    "spindle_velocity": "Spindle SE velocity (mm/s)",
    "ia": "Ia (Hz)",
    "factors": "fv / fl factors",
    "energy": "Energy (J)",
}
DEFAULT_GROUPS = ("forces", "lengths", "velocities", "spindle_velocity", "ia", "factors")

#: Above this many runs there are no per-run tabs (the per-model overlays remain).
MAX_RUN_TABS = 24
#: A view with more series than this shows no legend (hovering still names each series).
MAX_LEGEND_SERIES = 12


@dataclass(frozen=True)
class Signal:
    column: str
    group: str
    label: str
    color: tuple[int, int, int]
    needs: str | None = None  # model flag the signal needs: "spindle", "fv", "fl"


SIGNALS = (
    Signal("se_force_N", "forces", "SE force", (31, 119, 180)),
    Signal("se_left_force_N", "forces", "left SE force", (23, 190, 207)),
    Signal("ce_force_N", "forces", "CE force", (214, 39, 40)),
    Signal("spindle_force_N", "forces", "spindle force", (44, 160, 44), "spindle"),
    Signal("total_length_mm", "lengths", "total length", (31, 119, 180)),
    Signal("ce_length_mm", "lengths", "CE length", (214, 39, 40)),
    Signal("spindle_se_length_mm", "lengths", "spindle SE length", (44, 160, 44), "spindle"),
    Signal("ce_velocity_cm_s", "velocities", "CE velocity", (255, 127, 14)),
    Signal("ce_velocity_filtered_cm_s", "velocities", "CE velocity filtered", (214, 39, 40)),
    Signal("spindle_se_velocity_filtered_mm_s", "spindle_velocity", "spindle SE velocity filtered",
           (44, 160, 44), "spindle"),
    Signal("ia_rate_hz", "ia", "Ia firing rate", (148, 103, 189), "spindle"),
    Signal("stimulus_frequency_hz", "ia", "stimulus frequency", (127, 127, 127)),
    Signal("fv_factor", "factors", "fv factor", (148, 103, 189), "fv"),
    Signal("fl_factor", "factors", "fl factor", (140, 86, 75), "fl"),
    Signal("work_ce_J", "energy", "CE work", (214, 39, 40)),
    Signal("work_load_J", "energy", "load work", (31, 119, 180)),
    Signal("dissipated_J", "energy", "dissipated", (255, 127, 14)),
    Signal("stored_energy_change_J", "energy", "stored energy change", (44, 160, 44)),
)


class RecordingError(InputError):
    """A recording cannot be written, read or viewed (one line, for the CLI)."""


# ----------------------------------------------------------------------------- naming


def _num(v: float) -> str:
    """A number as an entity-path-safe token: 2.5 -> 2p5, -1e-05 -> m1em05."""
    return f"{float(v):g}".replace("-", "m").replace(".", "p").replace("+", "")


@dataclass
class _Run:
    name: str  # entity name under /runs
    label: str  # for humans: "Model 4, 100 Hz, ef 5 N"
    short: str  # within its model's tab: "100 Hz, ef 5 N"
    model: int | None
    groups: dict[str, list[Signal]] = field(default_factory=dict)  # group -> signals recorded


def _describe(meta: dict, index: int) -> tuple[str, str, str, int | None]:
    """(entity name, label, short label, model) of a run from its attrs."""
    try:
        model = get_model(meta["model"])
        freq, load = int(meta["frequency_hz"]), float(meta["load_N"])
    except (KeyError, TypeError, ValueError):
        return f"run{index}", f"run {index}", f"run {index}", None
    name = f"m{model.number}_f{freq}_ef{_num(load)}"
    short = f"{freq} Hz, ef {load:g} N"
    extra = []
    if meta.get("stimulation") == "single_twitch":
        name += "_twitch"
        extra.append("twitch")
    end = meta.get("end")
    if end and end != model.end.name.lower():
        name += f"_end_{end}"
        extra.append(f"end={end}")
    phase = meta.get("reflex_phase")
    if phase and phase != "product":
        name += f"_{phase}"
        extra.append(f"{phase} reflex phase")
    for k, v in sorted(dict(meta.get("overrides") or {}).items()):
        name += f"_{k}{_num(v)}"
        extra.append(f"{k}={float(v):g}")
    if extra:
        short += ", " + ", ".join(extra)
    return name, f"Model {model.number}, {short}", short, model.number


def _signals(df: pd.DataFrame, model: int | None, groups: Sequence[str]) -> dict[str, list[Signal]]:
    flags = None if model is None else get_model(model)
    out: dict[str, list[Signal]] = {}
    for s in SIGNALS:
        if s.group not in groups or s.column not in df.columns:
            continue
        if flags is not None and s.needs is not None and not getattr(flags, s.needs):
            continue
        col = df[s.column].to_numpy()
        if col.dtype.kind == "f" and np.isnan(col).all():
            continue
        out.setdefault(s.group, []).append(s)
    return {g: out[g] for g in groups if g in out}


def _shade(rgb: tuple[int, int, int], j: int, n: int) -> list[int]:
    """Run j of n in one overlay: the signal's colour, mixed with up to 60 % white."""
    f = 0.0 if n <= 1 else 0.6 * j / (n - 1)
    return [round(c + (255 - c) * f) for c in rgb]


# ----------------------------------------------------------------------------- writing


def _time_column(df: pd.DataFrame, rows: slice):
    import rerun as rr

    if "time_s" not in df.columns:
        raise RecordingError("a frame has no time_s column (not a simulate()/load_run() frame)")
    t = np.asarray(df["time_s"].to_numpy()[rows], dtype=np.float64)
    ns = np.rint(t * 1e9).astype(np.int64)  # rerun's own float conversion truncates (0.0003 s -> 299999 ns)
    return rr.TimeColumn(TIMELINE, duration=ns.astype("timedelta64[ns]"))


def _frames(frames) -> Iterable[pd.DataFrame]:
    if isinstance(frames, pd.DataFrame):
        return [frames]
    return frames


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
    runs: list[_Run] = []
    try:
        try:
            rec.save(tmp)
        except RuntimeError as exc:  # the SDK's "Failed to create file: <reason>, path: <tmp>"
            raise RecordingError(f"cannot write {str(path)!r}: {str(exc).split(', path:')[0]}") from None
        used: set[str] = set()
        for i, df in enumerate(_frames(frames)):
            meta = dict(df.attrs.get("musclepipe") or {})
            name, label, short, model = _describe(meta, i)
            if name in used:
                suffix = str(meta.get("run_id") or "")[:8] or str(i)
                name = f"{name}_{suffix}"
                while name in used:
                    name = f"{name}_{i}"
            used.add(name)
            run = _Run(name, label, short, model, _signals(df, model, groups))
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
                rec.send_columns(f"{base}/{group}", indexes=[times], columns=rr.Scalars.columns(scalars=values))
        if not runs:
            raise RecordingError("no runs to record")
        _send_styles(rec, runs)
        rec.send_recording_name(recording_name or (runs[0].label if len(runs) == 1 else f"{len(runs)} runs"))
        rec.send_blueprint(_blueprint(runs), make_active=True, make_default=True)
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


def _by_model(runs: list[_Run]) -> dict[int | None, list[_Run]]:
    out: dict[int | None, list[_Run]] = {}
    for r in runs:
        out.setdefault(r.model, []).append(r)
    return dict(sorted(out.items(), key=lambda kv: (kv[0] is None, kv[0] or 0)))


def _send_styles(rec, runs: list[_Run]) -> None:
    import rerun as rr

    single = len(runs) == 1
    for members in _by_model(runs).values():
        for j, r in enumerate(members):
            for group, sigs in r.groups.items():
                names = [s.label if single else f"{s.label} · {r.short}" for s in sigs]
                colors = [_shade(s.color, j, len(members)) for s in sigs]
                rec.log(f"{ROOT}/{r.name}/{group}", rr.SeriesLines(names=names, colors=colors), static=True)


def _blueprint(runs: list[_Run]):
    """The viewer layout (see the module docstring)."""
    import rerun.blueprint as rrb

    def grid(name: str, members: list[_Run]):
        views = []
        for group, title in GROUPS.items():
            paths = [f"{ROOT}/{r.name}/{group}" for r in members if group in r.groups]
            if paths:
                n_series = sum(len(r.groups.get(group, ())) for r in members)
                views.append(rrb.TimeSeriesView(  # a legend of many overlaid runs would hide the plot
                    name=title, origin=ROOT, contents=paths,
                    plot_legend=rrb.PlotLegend(visible=n_series <= MAX_LEGEND_SERIES)))
        return rrb.Grid(*views, grid_columns=2, name=name)

    if len(runs) == 1:
        root = grid(runs[0].label, runs)
    else:
        tabs = []
        for model, members in _by_model(runs).items():
            title = "other runs" if model is None else f"Model {model}: {get_model(model).name}"
            tabs.append(grid(f"{title} ({len(members)} run{'s' if len(members) > 1 else ''})", members))
        if len(runs) <= MAX_RUN_TABS:
            tabs += [grid(r.label, [r]) for r in runs]
        root = rrb.Tabs(*tabs, active_tab=0)
    return rrb.Blueprint(root, rrb.TimePanel(timeline=TIMELINE), auto_layout=False, auto_views=False,
                         collapse_panels=False)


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


# ----------------------------------------------------------------------------- viewing


def _has_display() -> bool:
    if sys.platform.startswith("linux") or "bsd" in sys.platform:
        return any(os.environ.get(v) for v in ("DISPLAY", "WAYLAND_DISPLAY", "WAYLAND_SOCKET"))
    return True


def rerun_cli() -> list[str]:
    """The rerun CLI of this interpreter's rerun-sdk: its binary itself (so that terminating the
    process we start stops the viewer; ``python -m rerun_cli`` would leave it running), found as
    ``rerun_cli/__main__.py`` finds it, or ``python -m rerun_cli`` where that fails."""
    try:
        import rerun_cli as pkg
    except ImportError:
        raise RecordingError("the Rerun viewer is not installed (pip install rerun-sdk)") from None
    here = os.path.dirname(pkg.__file__)
    if os.environ.get("RERUN_CLI_PATH"):
        exe = os.environ["RERUN_CLI_PATH"]
    elif sys.platform == "darwin" and os.path.exists(os.path.join(here, "Rerun.app", "Contents", "MacOS", "Rerun")):
        exe = os.path.join(here, "Rerun.app", "Contents", "MacOS", "Rerun")
    else:
        exe = os.path.join(here, "rerun")
    if sys.platform.startswith("win") and not exe.endswith(".exe"):
        exe += ".exe"
    return [exe] if os.path.isfile(exe) else [sys.executable, "-m", "rerun_cli"]


def viewer_command(path: str | os.PathLike, *, web: bool = False) -> list[str]:
    """The command that opens ``path`` (see :func:`rerun_cli`)."""
    cmd = rerun_cli()
    if web:  # serves http://127.0.0.1:9090 (and gRPC on 9876), this machine only
        cmd += ["--web-viewer", "--bind", "127.0.0.1"]
    return cmd + [str(path)]


def view(path: str | os.PathLike, *, web: bool = False, wait: bool = True):
    """Open the Rerun viewer on a recording.

    Native viewer by default; ``web=True`` serves the web viewer on http://127.0.0.1:9090 instead
    (for a machine without a display; it runs until interrupted).  ``wait``: block until the viewer
    exits and return its exit status; otherwise return the :class:`subprocess.Popen`.  Raises
    :class:`RecordingError` (a ValueError) with one line if the file is missing, is not a
    recording, or there is no display for the native viewer.
    """
    path = Path(path)
    if not path.exists():
        raise RecordingError(f"no recording at {str(path)!r}")
    if not path.is_file():
        raise RecordingError(f"{str(path)!r} is not a file")
    with open(path, "rb") as f:
        head = f.read(4)
    if not head.startswith(b"RRF"):  # the .rrd/.rbl file magic
        raise RecordingError(f"{str(path)!r} is not a Rerun recording (.rrd)")
    if not web and not _has_display():
        raise RecordingError(f"no display to open the viewer on (DISPLAY/WAYLAND_DISPLAY unset); "
                             f"use the web viewer, or copy {str(path)!r} to a machine with a display "
                             f"and run `rerun {path.name}`")
    try:
        proc = subprocess.Popen(viewer_command(path, web=web))
    except OSError as exc:
        raise RecordingError(f"cannot start the Rerun viewer: {exc.strerror or exc}") from None
    if not wait:
        return proc
    try:
        return proc.wait()
    except KeyboardInterrupt:
        proc.terminate()
        return proc.wait()


__all__ = ["write_recording", "read_back", "view", "viewer_command", "rerun_cli", "RecordingError",
           "GROUPS", "DEFAULT_GROUPS", "SIGNALS", "TIMELINE", "MAX_RUN_TABS",
           "MAX_LEGEND_SERIES"]
