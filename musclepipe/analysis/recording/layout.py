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
class RunLayout:
    name: str  # entity name under /runs
    label: str  # for humans: "Model 4, 100 Hz, ef 5 N"
    short: str  # within its model's tab: "100 Hz, ef 5 N"
    model: int | None
    groups: dict[str, list[Signal]] = field(default_factory=dict)  # group -> signals recorded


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


def _shade(rgb: tuple[int, int, int], j: int, n: int) -> list[int]:
    """Run j of n in one overlay: the signal's colour, mixed with up to 60 % white."""
    f = 0.0 if n <= 1 else 0.6 * j / (n - 1)
    return [round(c + (255 - c) * f) for c in rgb]


# ----------------------------------------------------------------------------- styles and blueprint


def _by_model(runs: list[RunLayout]) -> dict[int | None, list[RunLayout]]:
    out: dict[int | None, list[RunLayout]] = {}
    for r in runs:
        out.setdefault(r.model, []).append(r)
    return dict(sorted(out.items(), key=lambda kv: (kv[0] is None, kv[0] or 0)))


def send_styles(rec, runs: list[RunLayout]) -> None:
    import rerun as rr

    single = len(runs) == 1
    for members in _by_model(runs).values():
        for j, r in enumerate(members):
            for group, sigs in r.groups.items():
                names = [s.label if single else f"{s.label} · {r.short}" for s in sigs]
                colors = [_shade(s.color, j, len(members)) for s in sigs]
                rec.log(f"{ROOT}/{r.name}/{group}", rr.SeriesLines(names=names, colors=colors), static=True)


def blueprint(runs: list[RunLayout]):
    """The viewer layout (see the module docstring)."""
    import rerun.blueprint as rrb

    def grid(name: str, members: list[RunLayout]):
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
