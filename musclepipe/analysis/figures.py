"""The thesis's chapter-5 figures, re-drawn from the swept runs (PNG, thesis axes and units).

The runs come from the data directory (:class:`~musclepipe.analysis.runs.RunSource` over
:data:`FIGURE_CONFIGS`: ``configs/thesis.toml``, ``configs/figures.toml`` for the few runs only
a figure needs, ``configs/quick-release.toml`` for Figs 5.56-5.62).

Each figure is one :class:`Figure` row: the runs it overlays, the signal, the axis labels and
the thesis's values drawn as dashed lines where the thesis prints them (Tables 5.1-5.5).
:func:`draw` / :func:`draw_quick_release` return the matplotlib figures (drawn outside pyplot,
so nothing global is left open); :func:`render` / :func:`render_quick_release` write them as PNGs.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from musclepipe.analysis.captions import CAPTIONS_CSV, captions_frame, release_derivatives
from musclepipe.analysis.runs import FIGURES_CONFIG, QUICK_RELEASE_CONFIG, THESIS_CONFIG, Trace, as_source, trace_frame
from musclepipe.model.relations import FREQUENCIES_HZ
from musclepipe.model.thesis import reference_tables
from musclepipe.pipeline.io import save_figure, write_csv_atomic

#: The configs whose runs the figures draw.
FIGURE_CONFIGS = (THESIS_CONFIG, FIGURES_CONFIG, QUICK_RELEASE_CONFIG)


@dataclass(frozen=True)
class Figure:
    number: str  # thesis figure number, e.g. "5.1"
    title: str
    column: str
    ylabel: str
    traces: tuple[Trace, ...]
    thesis_table: float | None = None  # overlay this table's values (by frequency)
    xlim: tuple[float, float] | None = None
    extra: dict = field(default_factory=dict)


def _all_f(model, load=0.0, **kw):
    return tuple(Trace(model, f, load, f"{f} Hz", **kw) for f in sorted(FREQUENCIES_HZ, reverse=True))


_L = "CE length (mm)"
_F = "Force on SE (N)"
_IA = "Firing rate (1/s)"

FIGURES: tuple[Figure, ...] = (
    Figure("5.1", "Model 1: buildup force for all frequencies", "se_force_N", "Buildup force (N)", _all_f(1), 5.1),
    Figure("5.2", "Model 1: CE length for all frequencies", "ce_length_mm", _L, _all_f(1), 5.2),
    Figure("5.3", "Model 1, 100 Hz, muscle mass 200 g", "se_force_N", "Buildup force (N)",
           (Trace(1, 100, 0, "200 g", (("muscle_mass", 0.2),)), Trace(1, 100, 0, "20 g"))),
    Figure("5.4", "Model 1, 100 Hz, no damping (b = 0)", "se_force_N", "Buildup force (N)",
           (Trace(1, 100, 0, "b = 0", (("pe_damping", 0.0),)),)),
    Figure("5.5", "Model 1, 100 Hz, PE natural length 30 mm", "se_force_N", "Buildup force (N)",
           (Trace(1, 100, 0, "PE 30 mm", (("pe_rest_length", 0.030),)),)),
    Figure("5.6", "Model 1, 100 Hz, PE natural length 30 mm", "ce_length_mm", _L,
           (Trace(1, 100, 0, "PE 30 mm", (("pe_rest_length", 0.030),)),)),
    Figure("5.7", "Model 1: CE length, single twitch", "ce_length_mm", _L, (Trace(1, 100, 0, "b = 49", twitch=True),)),
    Figure("5.8", "Model 1: force on SE, single twitch", "se_force_N", _F, (Trace(1, 100, 0, "b = 49", twitch=True),)),
    Figure("5.9", "Model 1: force on SE, b = 500 N s/m, single twitch", "se_force_N", _F,
           (Trace(1, 100, 0, "b = 500", (("pe_damping", 500.0),), twitch=True),)),
    Figure("5.10", "Model 1: CE length, b = 500 N s/m, single twitch", "ce_length_mm", _L,
           (Trace(1, 100, 0, "b = 500", (("pe_damping", 500.0),), twitch=True),)),
    Figure("5.11", "Model 1: CE velocity, 100 Hz", "ce_velocity_cm_s", "CE velocity (cm/s)", (Trace(1, 100, 0, "100 Hz"),)),
    Figure("5.16", "Model 2: force on SE, 100 Hz, ef = 0 N, 5 s", "se_force_N", _F, (Trace(2, 100, 0, "100 Hz", duration=5.0),)),
    Figure("5.17", "Model 2: CE length, 100 Hz, ef = 0 N", "ce_length_mm", _L, (Trace(2, 100, 0, "100 Hz"),)),
    Figure("5.18", "Model 2: CE velocity before/after the filter, 100 Hz, ef = 1 N", "ce_velocity_cm_s",
           "CE velocity (cm/s)", (Trace(2, 100, 1.0, "unfiltered"),), extra={"filtered": True}),
    Figure("5.19", "Model 2: CE length for all frequencies, ef = 0 N, 5 s", "ce_length_mm", _L, _all_f(2, duration=5.0)),
    Figure("5.20", "Models 1, 2, 3: CE length, 100 Hz, ef = 0 N", "ce_length_mm", _L,
           (Trace(1, 100, 0, "Model 1", duration=2.0), Trace(2, 100, 0, "Model 2", duration=2.0), Trace(3, 100, 0, "Model 3"))),
    Figure("5.21", "Model 3: CE length for all frequencies, ef = 1 N", "ce_length_mm", _L, _all_f(3, 1.0)),
    Figure("5.22", "Models 2, 3, 4: CE length, 100 Hz, ef = 5 N", "ce_length_mm", _L,
           (Trace(2, 100, 5.0, "Model 2", duration=2.0), Trace(3, 100, 5.0, "Model 3"), Trace(4, 100, 5.0, "Model 4"))),
    Figure("5.23", "Model 5: buildup force for all frequencies", "se_force_N", "Buildup force (N)", _all_f(5), 5.3),
    Figure("5.25", "Model 5, 100 Hz: with and without spindle damping", "se_force_N", "Buildup force (N)",
           (Trace(5, 100, 0, "b = 5"), Trace(5, 100, 0, "b = 0", (("spindle_pe_damping", 0.0),)))),
    Figure("5.27", "Model 6: force read from the spindle SE, 100 Hz, ef = 0 N", "spindle_force_N",
           "Force on the spindle SE (N)", (Trace(6, 100, 0.0, "100 Hz"),)),
    Figure("5.28", "Models 4 and 7: CE length, 100 Hz, ef = 20 N", "ce_length_mm", _L,
           (Trace(4, 100, 20.0, "Model 4"), Trace(7, 100, 20.0, "Model 7"))),
    *(Figure(n, f"Model 7: Ia feedback, {f} Hz, ef = 5 N", "ia_rate_hz", _IA, (Trace(7, f, 5.0, f"{f} Hz"),))
      for n, f in (("5.29", 100), ("5.30", 80), ("5.31", 60), ("5.32", 40), ("5.33", 20))),
    Figure("5.34", "Model 7: Ia feedback, 40 Hz, ef = 10 N", "ia_rate_hz", _IA, (Trace(7, 40, 10.0, "40 Hz"),)),
    Figure("5.37", "Model 7: Ia feedback, ef = 25 N", "ia_rate_hz", _IA,
           (Trace(7, 100, 25.0, "100 Hz"), Trace(7, 60, 25.0, "60 Hz"), Trace(7, 20, 25.0, "20 Hz"))),
    Figure("5.40", "Model 7: spindle SE length, 100 Hz, ef = 0 N", "spindle_se_length_mm", "SE length (mm)",
           (Trace(7, 100, 0.0, "100 Hz"),)),
    Figure("5.42", "Model 8: Ia feedback, 100 Hz, ef = 0 N", "ia_rate_hz", _IA, (Trace(8, 100, 0.0, "100 Hz"),)),
    Figure("5.43", "Model 8: CE length, 100 Hz, ef = 0 N", "ce_length_mm", _L, (Trace(8, 100, 0.0, "100 Hz"),)),
    Figure("5.44", "Model 8: spindle SE length, 100 Hz, ef = 0 N", "spindle_se_length_mm", "SE length (mm)",
           (Trace(8, 100, 0.0, "100 Hz"),)),
    Figure("5.45", "Model 8: Ia feedback, 40 Hz, ef = 10 N", "ia_rate_hz", _IA, (Trace(8, 40, 10.0, "40 Hz"),)),
    Figure("5.46", "Model 8: spindle SE length, 40 Hz, ef = 10 N", "spindle_se_length_mm", "SE length (mm)",
           (Trace(8, 40, 10.0, "40 Hz"),)),
    Figure("5.47", "Model 8: CE length, 40 Hz, ef = 10 N", "ce_length_mm", _L, (Trace(8, 40, 10.0, "40 Hz"),)),
    Figure("5.48", "Model 9: total muscle length, 100 Hz, ef = 1 N", "total_length_mm", "Total muscle length (mm)",
           (Trace(9, 100, 1.0, "100 Hz"),)),
    Figure("5.49", "Model 9: onset of the release, 100 Hz, ef = 1 N", "total_length_mm", "Total muscle length (mm)",
           (Trace(9, 100, 1.0, "100 Hz"),), xlim=(0.99, 1.1)),
    Figure("5.50", "Model 9: force on the model, 100 Hz, ef = 1 N", "se_force_N", "Force (N)", (Trace(9, 100, 1.0, "100 Hz"),),
           5.5),
    Figure("5.51", "Model 9: total muscle length, 100 Hz, loads up to the saturation point", "total_length_mm",
           "Total muscle length (mm)", tuple(Trace(9, 100, ef, f"ef = {ef:g} N") for ef in (1.0, 2.0, 4.0, 6.0, 7.5))),
)


def _canvas(height: float):
    """A matplotlib figure of the report's size, outside pyplot (nothing global to close)."""
    from matplotlib.figure import Figure as MplFigure

    f = MplFigure(figsize=(7.5, height), dpi=110)
    return f, f.subplots()


def draw(fig: Figure, source=None):
    """The matplotlib figure of one catalogue entry: one line per trace (its run's ``column``
    against time), the filtered velocity where asked, and the thesis's table values as dashed
    lines in the colour of the trace at that frequency.  ``source``: a RunSource or a data
    directory (default ``data``)."""
    source = as_source(source, FIGURE_CONFIGS)
    ref = reference_tables()
    f, ax = _canvas(4.2)
    for tr in fig.traces:
        df = trace_frame(tr, source)
        line, = ax.plot(df.time_s, df[fig.column], lw=0.9, label=tr.label)
        if fig.extra.get("filtered"):
            ax.plot(df.time_s, df["ce_velocity_filtered_cm_s"], lw=1.2, label="after the 500-tap filter")
        if fig.thesis_table is not None:
            row = ref[(ref.table == fig.thesis_table) & (ref.frequency_hz == tr.frequency)]
            if len(row):
                ax.axhline(row.value.item(), color=line.get_color(), ls="--", lw=0.8)
    if fig.thesis_table is not None:
        ax.plot([], [], "k--", lw=0.8, label=f"thesis, Table {fig.thesis_table}")
    if fig.xlim:
        ax.set_xlim(*fig.xlim)
    ax.set_xlabel("Time (s)")
    ax.set_ylabel(fig.ylabel)
    ax.set_title(f"Fig. {fig.number} (reproduced): {fig.title}", fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="best")
    f.tight_layout()
    return f


def _save(f, out_dir: Path, number: str) -> Path:
    out_dir.mkdir(parents=True, exist_ok=True)
    path = out_dir / f"fig_{number.replace('.', '_')}.png"
    save_figure(f, path)  # whole or not at all (a full disk left a 0-byte PNG)
    return path


def render(fig: Figure, out_dir: Path, source=None) -> Path:
    """Draw one catalogue figure (:func:`draw`) and write it as ``out_dir/fig_5_N.png``."""
    return _save(draw(fig, source), Path(out_dir), fig.number)


def render_all(out_dir: str | Path, source=None, progress=None) -> list[Path]:
    """Every figure: the catalogue above and the quick-release Figs 5.56-5.62, from the runs of
    ``source`` (a RunSource or a data directory, default ``data``), and their captions
    (:func:`~musclepipe.analysis.captions.captions_frame`) as ``out_dir/captions.csv`` for the report.
    ``progress(label)``, if given, is called after each step (the CLI's progress bar):
    :data:`RENDER_STEPS` calls in all."""
    step = progress or (lambda label: None)
    source = as_source(source, FIGURE_CONFIGS)
    paths = []
    for fig in FIGURES:
        paths.append(render(fig, Path(out_dir), source))
        step(f"Fig {fig.number}")
    paths += render_quick_release(out_dir, source)
    step("quick release")
    write_csv_atomic(captions_frame(FIGURES, source), Path(out_dir) / CAPTIONS_CSV, index=False)
    step("captions")
    return paths


#: Progress steps of :func:`render_all`: one per catalogue figure, the quick-release set, the captions.
RENDER_STEPS = len(FIGURES) + 2

#: Drawn by :func:`render_quick_release` rather than from the catalogue.
QUICK_RELEASE_FIGURES = tuple(f"5.{n}" for n in range(56, 63))


def draw_quick_release(source=None) -> dict:
    """Figs 5.56-5.62 (number -> matplotlib figure): the quick-release force-velocity points of
    the thesis's methods (upper / middle points with their fits, the derivative method) against
    each frequency's own fv table on its V0 (:func:`quickrelease.table_vmax`, as they are scored), with
    the round trip of the documented model (handed the true parameters: a check of the simulator, not
    a method).  ``source``: a RunSource or a data directory (default ``data``)."""
    import numpy as np

    from musclepipe.analysis import quickrelease as qr
    from musclepipe.model.relations import fv

    runs = qr.thesis_runs(as_source(source, FIGURE_CONFIGS))
    pts = qr.thesis_points(runs)
    ours = qr.ours_samples(runs)
    x = np.linspace(0.0, 1.0, 200)
    figures = {}

    def implemented(ax, f):
        # each frequency's own table, on V0(f) (where it reaches zero), as the methods are scored
        ax.plot(x, fv(f, qr.table_vmax(f) * x) / fv(f, 0.0), "k-", lw=1.2, label="implemented fv (on its own V0)")

    def finish(fig, ax, number, title, xlabel="V / Vmax", ylabel="F / Fmax", **legend):
        ax.set_xlabel(xlabel)
        ax.set_ylabel(ylabel)
        ax.set_title(f"Fig. {number} (reproduced{title}", fontsize=9)
        ax.grid(alpha=0.3)
        ax.legend(**({"fontsize": 7} | legend))
        fig.tight_layout()
        figures[number] = fig

    for number, f in zip(("5.56", "5.57", "5.58", "5.59", "5.60"), (100, 80, 60, 40, 20)):
        fig, ax = _canvas(4.6)
        implemented(ax, f)
        sel = pts[(pts.frequency_hz == f) & pts.method.str.match("upper|middle")]
        for method, g in sel.groupby("method"):
            ax.plot(g.v_norm, g.f_norm, "o-" if method.startswith("middle") else "s--", ms=3, lw=0.7, label=method)
        o = ours[ours.frequency_hz == f]
        ax.plot(o.vf_cm_s / qr.table_vmax(f), o.fv_estimate / fv(f, 0.0), ".", ms=1, color="0.5",
                label="round trip (true parameters)")
        ax.set_xlim(-0.05, 1.05)
        ax.set_ylim(-0.05, 1.1)
        finish(fig, ax, number, f"): quick release after curve fitting, {f} Hz", fontsize=6, ncol=2)
    # Fig 5.61 shows the derivative block; we plot what it outputs: d(total length)/dt, every load
    fig, ax = _canvas(4.2)
    for load, t, d in release_derivatives(runs):
        ax.plot(t, d, lw=0.8, label=f"ef = {load:.2f} N")
    finish(fig, ax, "5.61", " as its output): derivative of the total length, 100 Hz", "Time (s)",
           "d(total length)/dt (cm/s)")
    fig, ax = _canvas(4.6)
    implemented(ax, 100)
    for f, g in pts[pts.method == "derivative"].groupby("frequency_hz"):
        ax.plot(g.v_norm, g.f_norm, "o-", ms=3, lw=0.8, label=f"derivative method, {f} Hz")
    finish(fig, ax, "5.62", "): force-velocity from the maximum negative derivative")
    return figures


def render_quick_release(out_dir: str | Path, source=None) -> list[Path]:
    """Figs 5.56-5.62 (:func:`draw_quick_release`) as ``out_dir/fig_5_N.png``, in number order."""
    return [_save(f, Path(out_dir), number) for number, f in draw_quick_release(source).items()]
