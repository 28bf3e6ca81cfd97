"""What a recording holds and how the viewer lays it out: the scopes (entities) and their
signals, the entity names of runs, the series styles and the blueprint (see the package doc)."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd

from musclepipe.errors import InputError
from musclepipe.model.catalogue import get_model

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

#: A view with more series than this shows no legend (hovering still names each series).
MAX_LEGEND_SERIES = 24
#: Colours of the runs overlaid in a model's tab, in run order (matplotlib's tab10, then tab20's light ones).
RUN_COLORS = ((31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40), (148, 103, 189), (140, 86, 75),
              (227, 119, 194), (127, 127, 127), (188, 189, 34), (23, 190, 207), (174, 199, 232), (255, 187, 120),
              (152, 223, 138), (255, 152, 150), (197, 176, 213), (196, 156, 148), (247, 182, 210), (199, 199, 199),
              (219, 219, 141), (158, 218, 229))
#: Overlaid runs: with at least this many, an axis spans the 10th-90th percentile of the runs' own
#: extremes, so that one divergent run (b = 0: CE velocity +-1000 cm/s) does not flatten the rest.
ROBUST_RANGE_RUNS = 5


@dataclass(frozen=True)
class Signal:
    column: str
    group: str
    label: str
    color: tuple[int, int, int]
    needs: str | None = None  # model flag the signal needs: "spindle", "reflex", "fv", "fl"
    overlay: bool = True  # a view of its own in a model's tab of overlaid runs


SIGNALS = (
    Signal("se_force_N", "forces", "SE force", (31, 119, 180)),
    Signal("se_left_force_N", "forces", "left SE force", (23, 190, 207), overlay=False),
    Signal("ce_force_N", "forces", "CE force", (214, 39, 40)),
    Signal("spindle_force_N", "forces", "spindle force", (44, 160, 44), "spindle", overlay=False),
    Signal("total_length_mm", "lengths", "total length", (31, 119, 180)),
    Signal("ce_length_mm", "lengths", "CE length", (214, 39, 40)),
    Signal("spindle_se_length_mm", "lengths", "spindle SE length", (44, 160, 44), "spindle"),
    Signal("ce_velocity_cm_s", "velocities", "CE velocity", (255, 127, 14)),
    Signal("ce_velocity_filtered_cm_s", "velocities", "CE velocity filtered", (214, 39, 40), overlay=False),
    Signal("spindle_se_velocity_filtered_mm_s", "spindle_velocity", "spindle SE velocity filtered",
           (44, 160, 44), "spindle", overlay=False),
    # the Ia panel only where Ia feeds back (Models 7-8): elsewhere the stimulus frequency is a flat line
    Signal("ia_rate_hz", "ia", "Ia firing rate", (148, 103, 189), "reflex"),
    Signal("stimulus_frequency_hz", "ia", "stimulus frequency", (127, 127, 127), "reflex", overlay=False),
    Signal("fv_factor", "factors", "fv factor", (148, 103, 189), "fv"),
    Signal("fl_factor", "factors", "fl factor", (140, 86, 75), "fl"),
    Signal("work_ce_J", "energy", "CE work", (214, 39, 40), overlay=False),
    Signal("work_load_J", "energy", "load work", (31, 119, 180), overlay=False),
    Signal("dissipated_J", "energy", "dissipated", (255, 127, 14), overlay=False),
    Signal("stored_energy_change_J", "energy", "stored energy change", (44, 160, 44), overlay=False),
)


class RecordingError(InputError):
    """A recording cannot be written, read or viewed (one line, for the CLI)."""


# ----------------------------------------------------------------------------- naming


def _num(v: float) -> str:
    """A number as an entity-path-safe token: 2.5 -> 2p5, -1e-05 -> m1em05."""
    return f"{float(v):g}".replace("-", "m").replace(".", "p").replace("+", "")


@dataclass
class RunLayout:
    name: str  # entity name under /runs
    label: str  # for humans: "Model 4, 100 Hz, ef 5 N"
    short: str  # within its model's tab: "100 Hz, ef 5 N"
    model: int | None
    groups: dict[str, list[Signal]] = field(default_factory=dict)  # group -> signals recorded
    ranges: dict[str, tuple[float, float]] = field(default_factory=dict)  # column -> (finite min, max)
    release_s: float | None = None  # Model 9: when the held end is let go (a marker in the lengths and forces)
    color: tuple[int, int, int] = RUN_COLORS[0]  # in its model's overlays (several runs)
    split: bool = False  # one entity per signal (several runs) instead of one per scope (one run)


def describe(meta: dict, index: int) -> tuple[str, str, str, int | None]:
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


def recorded_signals(df: pd.DataFrame, model: int | None, groups: Sequence[str]) -> dict[str, list[Signal]]:
    """Group -> the signals of that scope the run has (model flags, columns present, not all NaN)."""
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


def signal_ranges(df: pd.DataFrame, groups: dict[str, list[Signal]], rows: slice) -> dict[str, tuple[float, float]]:
    """Column -> (min, max) of its finite samples, for the overlays' axis ranges."""
    out = {}
    for sigs in groups.values():
        for s in sigs:
            x = np.asarray(df[s.column].to_numpy()[rows], dtype=np.float64)
            x = x[np.isfinite(x)]
            if len(x):
                out[s.column] = (float(x.min()), float(x.max()))
    return out


def axis_range(members: list["RunLayout"], column: str) -> tuple[float, float] | None:
    """The y range of an overlay of ``column``: every run's extremes, or with
    :data:`ROBUST_RANGE_RUNS` runs or more the 10th percentile of their minima to the 90th of their
    maxima (one divergent run of a model's 16 is left off-scale), padded by 5 %."""
    spans = np.array([r.ranges[column] for r in members if column in r.ranges])
    if not len(spans):
        return None
    if len(spans) >= ROBUST_RANGE_RUNS:
        lo = float(np.quantile(spans[:, 0], 0.1, method="higher"))  # an actual run's extreme, not one interpolated
        hi = float(np.quantile(spans[:, 1], 0.9, method="lower"))
    else:
        lo, hi = float(spans[:, 0].min()), float(spans[:, 1].max())
    pad = 0.05 * (hi - lo) if hi > lo else max(abs(hi) * 0.05, 1e-3)
    return lo - pad, hi + pad


# ----------------------------------------------------------------------------- styles and blueprint


def _by_model(runs: list[RunLayout]) -> dict[int | None, list[RunLayout]]:
    out: dict[int | None, list[RunLayout]] = {}
    for r in runs:
        out.setdefault(r.model, []).append(r)
    return dict(sorted(out.items(), key=lambda kv: (kv[0] is None, kv[0] or 0)))


def signal_path(run: RunLayout, sig: Signal) -> str:
    """The entity of one signal of a run in a recording of several runs."""
    return f"{ROOT}/{run.name}/{sig.group}/{sig.column}"


def send_styles(rec, runs: list[RunLayout]) -> None:
    """Static series styles: one run's scope entities get their signals' names and colours; in a
    recording of several runs each signal entity gets its run's colour and name (the legend of its
    model's overlays).  Plus the release marker's style."""
    import rerun as rr

    for r in runs:
        for group, sigs in r.groups.items():
            if r.split:
                for s in sigs:
                    rec.log(signal_path(r, s), rr.SeriesLines(names=[r.short], colors=[r.color]), static=True)
            else:
                rec.log(f"{ROOT}/{r.name}/{group}", rr.SeriesLines(names=[s.label for s in sigs],
                                                                   colors=[s.color for s in sigs]), static=True)
        if r.release_s is not None:
            rec.log(f"{ROOT}/{r.name}/release", rr.SeriesPoints(names=["release"], colors=[(0, 0, 0)],
                                                                markers=["cross"], marker_sizes=[6.0]), static=True)


def _scope_grid(name: str, members: list[RunLayout]):
    """A grid of the thesis's scopes, each a view of the members' scope entities (one run: its own tab)."""
    import rerun.blueprint as rrb

    views = []
    for group, title in GROUPS.items():
        paths = [f"{ROOT}/{r.name}/{group}" for r in members if group in r.groups]
        paths += [f"{ROOT}/{r.name}/release" for r in members if r.release_s is not None and group == "lengths"]
        if paths:
            n_series = sum(len(r.groups.get(group, ())) for r in members)
            views.append(rrb.TimeSeriesView(name=title, origin=ROOT, contents=paths,
                                            plot_legend=rrb.PlotLegend(visible=n_series <= MAX_LEGEND_SERIES)))
    return rrb.Grid(*views, grid_columns=2, name=name)


def _overlay_grid(name: str, members: list[RunLayout]):
    """A model's runs overlaid: one view per signal holding that signal's entity of every run, each
    in its run's colour and named by the run (static styles: the legend), the y axis robust to a
    divergent run (:func:`axis_range`); Model 9's release markers in the total-length view.  No
    blueprint overrides: with a few hundred of them the web viewer (rerun 0.41) ingested nothing."""
    import rerun.blueprint as rrb

    views = []
    for sig in SIGNALS:
        if not sig.overlay:
            continue
        having = [r for r in members if sig in r.groups.get(sig.group, ())]
        if not having:
            continue
        paths = [signal_path(r, sig) for r in having]
        if sig.column == "total_length_mm":
            paths += [f"{ROOT}/{r.name}/release" for r in having if r.release_s is not None]
        unit = GROUPS[sig.group].rsplit(" (", 1)[-1].rstrip(")") if "(" in GROUPS[sig.group] else "-"
        lo_hi = axis_range(having, sig.column)
        views.append(rrb.TimeSeriesView(
            name=f"{sig.label} ({unit})", origin=ROOT, contents=paths,
            axis_y=None if lo_hi is None else rrb.ScalarAxis(range=lo_hi),
            # the legend in the tab's first view only (a run has one colour in all of them): in
            # every view a legend of 16 runs covered a third of the plot (browser-check screenshot)
            plot_legend=rrb.PlotLegend(visible=not views and len(having) <= MAX_LEGEND_SERIES)))
    return rrb.Grid(*views, grid_columns=2, name=name)


def blueprint(runs: list[RunLayout]):
    """The viewer layout (see the package docstring): one run, a grid of its scopes; several, a
    tab per model of its runs overlaid."""
    import rerun.blueprint as rrb

    if len(runs) == 1 and not runs[0].split:
        root = _scope_grid(runs[0].label, runs)
    else:
        tabs = []
        for model, members in _by_model(runs).items():
            title = "other runs" if model is None else f"Model {model}: {get_model(model).name}"
            tabs.append(_overlay_grid(f"{title} ({len(members)} run{'s' if len(members) > 1 else ''})", members))
        root = rrb.Tabs(*tabs, active_tab=0)
    return rrb.Blueprint(root, rrb.TimePanel(timeline=TIMELINE), auto_layout=False, auto_views=False,
                         collapse_panels=False)
