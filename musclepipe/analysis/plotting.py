"""``musclepipe.plot(frame)``: the usual panels of one run or several, for a notebook.

Panels, stacked on one time axis, as the thesis's scopes show them (§5.1):

* ``force``: the SE (tendon) force, N;
* ``lengths``: the CE length and the total length (Body1 to Body3), mm;
* ``velocity``: the filtered CE velocity, cm/s (what the fv relation reads, §4.3.2.2);
* ``ia``: the Ia afferent rate, Hz -- drawn by default only for runs of a model with the stretch
  reflex (Models 7-8, §4.3.2.7), where it is a signal rather than a flat line.

A frame is what :func:`musclepipe.simulate` returns or :func:`musclepipe.pipeline.load_run` reads
(``df.attrs["musclepipe"]`` names its model); several frames are drawn over each other, one
colour per run, with a legend.  A frame without a panel's column is one
:class:`~musclepipe.errors.InputError` line naming it.  matplotlib is imported on the first call.
"""

from __future__ import annotations

from typing import Sequence

from musclepipe.errors import InputError
from musclepipe.numerics.quantities import require_columns

#: panel -> (columns drawn, y label)
PANELS = {
    "force": (("se_force_N",), "SE force (N)"),
    "lengths": (("ce_length_mm", "total_length_mm"), "length (mm)"),
    "velocity": (("ce_velocity_filtered_cm_s",), "CE velocity, filtered (cm/s)"),
    "ia": (("ia_rate_hz",), "Ia rate (Hz)"),
}
#: models with the stretch reflex (Ia drives the stimulus), §4.3.2.7
REFLEX_MODELS = (7, 8)


def _label(df, i: int) -> str:
    m = df.attrs.get("musclepipe", {})
    if not m:
        return f"run {i + 1}"
    parts = [f"model {m.get('model')}", f"{m.get('frequency_hz')} Hz", f"{m.get('load_N', 0):g} N"]
    parts += [f"{k}={v:g}" for k, v in (m.get("overrides") or {}).items()]
    return ", ".join(parts)


def plot(frames, panels: Sequence[str] | None = None, labels: Sequence[str] | None = None, *,
         figsize: tuple[float, float] | None = None):
    """Draw ``frames`` (one DataFrame or a list) in ``panels`` (default force, lengths, velocity,
    and ia where a run has the reflex); return the matplotlib Figure.  ``labels``: one legend
    entry per frame (default: model, frequency, load and overrides from its metadata)."""
    import pandas as pd

    frames = [frames] if isinstance(frames, pd.DataFrame) else list(frames)
    if not frames:
        raise InputError("plot needs at least one frame (a DataFrame from musclepipe.simulate)")
    if panels is None:
        reflex = any(f.attrs.get("musclepipe", {}).get("model") in REFLEX_MODELS for f in frames)
        panels = ("force", "lengths", "velocity") + (("ia",) if reflex else ())
    unknown = [p for p in panels if p not in PANELS]
    if unknown:
        raise InputError(f"plot panel {unknown[0]!r} is not one of {', '.join(PANELS)}")
    if labels is not None and len(labels) != len(frames):
        raise InputError(f"plot got {len(labels)} labels for {len(frames)} frames")
    for f in frames:
        require_columns(f, ("time_s",) + tuple(c for p in panels for c in PANELS[p][0]), f"plot of {', '.join(panels)}")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(len(panels), 1, sharex=True, squeeze=False,
                             figsize=figsize or (7.0, 1.9 * len(panels) + 0.6))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for i, df in enumerate(frames):
        colour = colours[i % len(colours)]
        label = labels[i] if labels is not None else _label(df, i)
        for ax, panel in zip(axes[:, 0], panels):
            columns, _ = PANELS[panel]
            for j, c in enumerate(columns):  # CE solid, total length dashed
                ax.plot(df["time_s"], df[c], color=colour, ls="-" if j == 0 else "--", lw=1.0,
                        label=label if (ax is axes[0, 0] and j == 0) else None)
    for ax, panel in zip(axes[:, 0], panels):
        ax.set_ylabel(PANELS[panel][1] + ("\n(solid CE, dashed total)" if panel == "lengths" else ""), fontsize=8)
        ax.grid(alpha=0.3)
    axes[-1, 0].set_xlabel("time (s)")
    axes[0, 0].legend(fontsize=7, loc="best")
    fig.tight_layout()
    return fig
