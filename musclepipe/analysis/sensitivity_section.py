"""The report's sensitivity section: reads what ``musclepipe sensitivity`` wrote (OUT/indices.csv,
OUT/study.json, OUT/indices.png) and returns Markdown with findings computed from the indices.

Reads files only (the analysis layer never runs the simulator): the study is run before the
report, by ``make reproduce`` (``configs/sensitivity-thesis.toml`` -> ``reports/sensitivity``).
"""

from __future__ import annotations

import json
from dataclasses import dataclass
from pathlib import Path

import pandas as pd

CASE = ("model", "frequency_hz", "load_N")
#: a total index whose 95 % upper bound is below this is reported as negligible
NEGLIGIBLE = 0.02
COMMAND = "musclepipe sensitivity configs/sensitivity-thesis.toml --data data/sensitivity --out reports/sensitivity"


@dataclass(frozen=True)
class Section:
    markdown: str
    figure: Path | None  # indices.png, or None when the study has not been run
    image_line: str = ""  # the figure's Markdown line (the HTML report embeds it)


def _case(key, cols) -> str:
    fmt = {"model": "Model {}", "frequency_hz": "{} Hz", "load_N": "{} N"}
    return ", ".join(fmt[c].format(f"{v:g}" if isinstance(v, float) else v) for c, v in zip(cols, key))


def findings(indices: pd.DataFrame) -> list[str]:
    """One sentence per case and output: the parameter with the largest total index, its S1,
    the share of variance in interactions (1 - sum S1), and the parameters whose ST is
    negligible (upper end of its interval below :data:`NEGLIGIBLE`)."""
    cols = [c for c in CASE if c in indices.columns]
    groups = indices.groupby(cols + ["output"], sort=False) if cols else indices.groupby(["output"], sort=False)
    out = []
    for key, g in groups:
        key = key if isinstance(key, tuple) else (key,)
        where, output = _case(key[:-1], cols), key[-1]
        g = g.dropna(subset=["ST"])
        if g.empty:
            out.append(f"{where + ': ' if where else ''}`{output}`: no indices (every block left out)")
            continue
        top = g.sort_values("ST", ascending=False)
        first = top.iloc[0]
        second = top.iloc[1] if len(top) > 1 else None
        null = sorted(g.loc[g["ST"] + g["ST_conf"] < NEGLIGIBLE, "parameter"])
        inter = 1.0 - float(g["S1"].clip(lower=0).sum())
        text = (f"{where + ': ' if where else ''}`{output}` is driven most by `{first.parameter}` "
                f"(ST {first.ST:.2f} ± {first.ST_conf:.2f}, S1 {first.S1:.2f}"
                f"{'; its interval reaches 0: not resolved at this N' if first.ST - first.ST_conf <= 0 else ''})")
        if second is not None:
            text += f", then `{second.parameter}` (ST {second.ST:.2f} ± {second.ST_conf:.2f})"
        text += f"; interactions carry {max(inter, 0.0):.0%} of the variance (1 − ΣS1)"
        if null:
            text += f"; ST below {NEGLIGIBLE:g} (95 %) for {', '.join(f'`{p}`' for p in null)}"
        dropped = int(g["blocks_dropped"].max()) if "blocks_dropped" in g else 0
        if dropped:
            text += f" ({dropped} of {dropped + int(g['blocks_used'].max())} base samples left out: runs without a value)"
        out.append(text + ".")
    return out


def sensitivity_section(folder: str | Path, relative_to: str | Path | None = None) -> Section:
    """The section's Markdown from ``folder`` (where ``musclepipe sensitivity`` wrote); the
    figure's link is relative to ``relative_to`` (the report's folder) where it can be."""
    folder = Path(folder)
    csv = folder / "indices.csv"
    if not csv.is_file():
        return Section(f"## Sensitivity\n\nNot run here (no `{csv.parent.name}/indices.csv` beside the report): "
                       f"`{COMMAND}` writes it.\n", None)
    indices = pd.read_csv(csv)
    study = {}
    if (folder / "study.json").is_file():
        study = json.loads((folder / "study.json").read_text())
    cfg = study.get("config", {})
    names = ", ".join(f"`{p[0]}` [{p[1]:.4g}, {p[2]:.4g}]" for p in cfg.get("parameters", []))
    method = cfg.get("method", "sobol")
    head = (f"{'Sobol indices (Saltelli sampling, N = ' + str(cfg.get('samples')) + ')' if method == 'sobol' else 'Morris screening'}"
            f" of {study.get('points', '?')} points per case, {study.get('cases', '?')} cases "
            f"({study.get('sweep', {}).get('runs', '?')} runs, summaries only), each parameter uniform on {names}. "
            f"Intervals are 95 % bootstrap intervals; `{COMMAND}` wrote them.")
    fig = folder / "indices.png"
    figure = fig if fig.is_file() else None
    line = ""
    if figure is not None:
        rel = fig
        if relative_to is not None and fig.resolve().is_relative_to(Path(relative_to).resolve()):
            rel = fig.resolve().relative_to(Path(relative_to).resolve())
        line = f"![sensitivity indices]({rel})"
    body = findings(indices) if method == "sobol" else _morris(indices)
    body += _no_pull(folder / "points.csv")
    md = "\n".join(["## Sensitivity", "", head, "", *[f"- {b}" for b in body], "", line, ""])
    return Section(md, figure, line)


def _morris(indices: pd.DataFrame) -> list[str]:
    out = []
    for output, g in indices.groupby("output", sort=False):
        top = g.sort_values("mu_star", ascending=False).iloc[0]
        out.append(f"`{output}`: largest mu* `{top.parameter}` ({top.mu_star:.3g} ± {top.mu_star_conf:.3g}, "
                   f"sigma {top.sigma:.3g}).")
    return out


def _no_pull(points_csv: Path) -> list[str]:
    """Where points of the design do not pull at all (saturation point <= 0), say how many: their
    build-up time is undefined, and the indices of the other quantities include them."""
    if not points_csv.is_file():
        return []
    p = pd.read_csv(points_csv)
    if "saturation_point_N" not in p:
        return []
    cols = [c for c in CASE if c in p.columns]
    bad = p.assign(no_pull=p["saturation_point_N"] <= 0).groupby(cols, sort=False)["no_pull"].agg(["sum", "size"])
    bad = bad[bad["sum"] > 0]
    if bad.empty:
        return []
    where = "; ".join(f"{_case(k if isinstance(k, tuple) else (k,), cols)}: {int(r['sum'])} of {int(r['size'])}"
                      for k, r in bad.iterrows())
    return [f"Points whose saturation point is <= 0 (no net pull; their build-up time is undefined and their "
            f"blocks are left out of its indices): {where}."]


def sensitivity_study(out: Path):
    """The report's study section (:class:`musclepipe.analysis.report_parts.StudySection`) from
    ``out/sensitivity`` (``make sensitivity`` writes there), or None where the study did not run."""
    from musclepipe.analysis.report_parts import StudySection

    folder = Path(out) / "sensitivity"
    if not (folder / "indices.csv").is_file():
        return None
    s = sensitivity_section(folder, out)
    body = s.markdown.replace("## Sensitivity\n", "", 1).replace(s.image_line, "") if s.image_line else \
        s.markdown.replace("## Sensitivity\n", "", 1)
    figures = ((s.figure, "Sobol indices of the thesis's quantities: first-order S1 and total ST per parameter, "
                "with 95 % bootstrap intervals, one panel per output and case (`musclepipe sensitivity`)."),) \
        if s.figure is not None else ()
    return StudySection("Sensitivity", body.strip(), figures)
