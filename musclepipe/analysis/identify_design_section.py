"""The report's section on the quick-release protocol designed for ``musclepipe identify``
(docs/identify.md): reads what ``musclepipe identify-design --out OUT/identify-design`` wrote
(widths.csv, summary.txt, design.png) and returns its section, or None where it did not run.
Reads files only (the analysis layer never runs the simulator); docs/identify.md has the method.
"""

from __future__ import annotations

from pathlib import Path

import pandas as pd

from musclepipe.analysis.markdown import table_lines

COMMAND = "musclepipe identify-design --out reports/identify-design"
IDENTIFIED_HALF_WIDTH = 0.03  # musclepipe.studies.identify.fit.MAX_HALFWIDTH (a study's constant, not imported)


def identify_design_study(out: Path):
    from musclepipe.analysis.report_parts import StudySection

    folder = Path(out) / "identify-design"
    csv = folder / "widths.csv"
    if not csv.is_file():
        return None
    w = pd.read_csv(csv)
    pinned = {}
    for name in ("thesis", "designed"):
        ok = w[f"{name}_explored"] & (w[f"{name}_half_width"] <= IDENTIFIED_HALF_WIDTH) & (w.velocity_cm_s != 0)
        pinned[name] = ", ".join(f"{v:g}" for v in w.velocity_cm_s[ok]) or "none"
    t = w[w.target]
    lines = [f"`{COMMAND}` searched clamp settings, loads (assisting and above-isometric included), release time "
             "and record lengths by the identify fit's Fisher information (docs/identify.md). At the thesis's "
             f"muscle, 1 um and 1 % Fmax noise at 1 kHz, the nodes pinned (explored, 95 % half-width <= "
             f"{IDENTIFIED_HALF_WIDTH:g} fv(0)) are {pinned['thesis']} cm/s with the thesis protocol and "
             f"{pinned['designed']} cm/s with the designed one; the largest half-width over the target nodes "
             f"({', '.join(f'{v:g}' for v in t.velocity_cm_s)} cm/s) is {t.designed_half_width.max():.2g} against "
             f"{t.thesis_half_width.max():.2g}.", ""]

    def width(r, n: str) -> str:
        return f"{getattr(r, f'{n}_half_width'):.2g}{'' if getattr(r, f'{n}_explored') else ' (outside)'}"

    lines += table_lines(["node (cm/s)", "thesis protocol", "designed"],
                         [(f"{r.velocity_cm_s:g}", width(r, "thesis"), width(r, "designed")) for r in w.itertuples()])
    summary = folder / "summary.txt"
    if summary.is_file():
        lines += ["", "The search's summary:", "", "```", summary.read_text().strip(), "```"]
    fig = folder / "design.png"
    figures = ((fig, "Predicted 95 % half-widths of fv/fv(0) per node, thesis protocol and designed "
                "(`musclepipe identify-design`); x: outside the explored velocities."),) if fig.is_file() else ()
    return StudySection("A quick-release protocol designed for identification", "\n".join(lines), figures)
