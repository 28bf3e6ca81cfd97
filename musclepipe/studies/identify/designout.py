"""A design search's files (``musclepipe identify-design``, docs/identify.md): protocol.toml (the
designed protocol as a sweep config), widths.csv (95 % half-widths of fv/fv(0) per node, thesis
protocol and designed side by side, at the nominal muscle), search.csv (the criterion at every
release time searched), summary.txt and design.png (half-widths against velocity, both)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pandas as pd

from musclepipe.pipeline.io import write_outputs as write_files
from musclepipe.studies.identify.design import PRIOR_HALF_WIDTH
from musclepipe.studies.identify.fit import MAX_HALFWIDTH
from musclepipe.studies.identify.protocol import to_config
from musclepipe.studies.identify.search import Design, target_nodes

COMMAND = "musclepipe identify-design --out DIR"


def widths_table(d: Design) -> pd.DataFrame:
    w, t = d.chosen, d.thesis
    return pd.DataFrame({"velocity_cm_s": w.nodes, "target": target_nodes(w.nodes, d.budget.target_cm_s),
                         "thesis_half_width": t.half_width, "thesis_explored": t.explored,
                         "designed_half_width": w.half_width, "designed_explored": w.explored})


def summary_lines(d: Design) -> list[str]:
    b, w = d.budget, d.chosen
    lines = [f"criterion = {b.criterion} of log10 95 % half-widths over the target nodes "
             f"({', '.join(f'{v:g}' for v in w.nodes[target_nodes(w.nodes, b.target_cm_s)])} cm/s), "
             f"mean over {len(d.chosen_by_muscle)} design muscle(s)",
             f"criterion_designed = {d.score:.4f}",
             f"criterion_thesis = {d.thesis_score:.4f}",
             f"release_time_s = {w.protocol.release_s:g}",
             f"trials = {len(w.protocol.trials)} (searched: {d.candidates} candidates over "
             f"{len(d.by_release)} release times)"]
    for t in w.protocol.trials:
        ce = t.ce_initial_m
        lines.append(f"  clamp CE {ce * 1e3:g} mm (CE {d.hold_ratio_by_ce[ce]:.3f} Lo in the hold), load "
                     f"{t.load_fraction:+g} Fiso = {t.load_fraction * d.fiso_by_hold[ce]:.4g} N, record "
                     f"{t.post_s:g} s after the release")
    for k, (dw, tw) in enumerate(zip(d.chosen_by_muscle, d.thesis_by_muscle)):
        lines.append(f"explored_cm_s muscle {k}{' (nominal)' if k == 0 else ''} = designed {dw.vf_range[0]:.3g} .. "
                     f"{dw.vf_range[1]:.3g}, thesis {tw.vf_range[0]:.3g} .. {tw.vf_range[1]:.3g}")
    lines.append(f"seconds = {d.seconds:.0f}")
    return lines


def header(d: Design) -> str:
    w = d.chosen
    tn = target_nodes(w.nodes, d.budget.target_cm_s)
    return (f"A quick-release protocol for `musclepipe identify`, written by `{COMMAND}` (docs/identify.md,\n"
            f"issue 13 item 5).  Model 9 at {w.protocol.frequency} Hz, released at {w.protocol.release_s:g} s; each grid "
            "is one clamp setting\n(ce_initial_length) and record length, its loads computed for the thesis's muscle "
            "from the\nfractions of the hold's isometric force that the search chose (the label gives that force).\n"
            f"Chosen by the identify fit's Fisher information: nominal muscle explores {w.vf_range[0]:.3g} .. "
            f"{w.vf_range[1]:.3g} cm/s,\n95 % half-widths of fv/fv(0) at the target nodes <= "
            f"{w.half_width[tn].max():.2g} (thesis protocol: {d.thesis.half_width[tn].max():.2g}).\n"
            "`musclepipe sweep` it; identify the runs with `musclepipe identify --data D --config THIS`.")


def plot(table: pd.DataFrame, target: tuple[float, float], frequency: int, path: Path) -> None:
    """Half-widths against node velocity, both protocols, from a :func:`widths_table`."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7.5, 4.8))
    ax.axvspan(*target, color="0.92", label=f"target {target[0]:g} .. {target[1]:g} cm/s")
    v = table["velocity_cm_s"].to_numpy()
    keep = v != 0
    for k, (name, label, c) in enumerate((("thesis", "thesis protocol", "C0"), ("designed", "designed", "C1"))):
        x = v + 0.3 * (2 * k - 1)
        hw = np.maximum(table[f"{name}_half_width"].to_numpy(), 1e-6)
        out = keep & ~table[f"{name}_explored"].to_numpy(bool)
        ax.semilogy(x[keep], hw[keep], "o-", color=c, label=label)
        ax.semilogy(x[out], hw[out], "kx", ms=6, label="outside the explored velocities" if k else None)
    ax.axhline(MAX_HALFWIDTH, color="grey", ls="--", lw=1, label=f"identified if below ({MAX_HALFWIDTH:g}) and explored")
    ax.axhline(PRIOR_HALF_WIDTH, color="grey", ls=":", lw=1, label="prior (no information)")
    ax.set(xlabel="fv node (cm/s)", ylabel="95 % half-width of fv/fv(0)")
    ax.set_title(f"Fisher-information widths at the nominal muscle, {frequency} Hz, 1 um and 1 % Fmax at 1 kHz",
                 fontsize=9)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.14), ncol=3)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_outputs(d: Design, out: str | Path) -> list[Path]:
    widths = widths_table(d)

    def png(tmp: Path) -> None:  # a file object: savefig would read the format off the temporary name's .tmp
        with open(tmp, "wb") as f:
            plot(widths, d.budget.target_cm_s, d.chosen.protocol.frequency, f)

    return write_files(out, {  # all renamed into place only once every one is written
        "protocol.toml": lambda p: p.write_text(to_config(d.chosen.protocol, d.fiso_by_hold, header(d))),
        "widths.csv": lambda p: widths.to_csv(p, index=False),
        "search.csv": lambda p: pd.DataFrame(d.by_release, columns=["release_time_s", "criterion"]).to_csv(p, index=False),
        "summary.txt": lambda p: p.write_text("\n".join(summary_lines(d)) + "\n"),
        "design.png": png})
