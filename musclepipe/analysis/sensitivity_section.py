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
    figures: tuple[Path, ...] = ()  # the index figures (one per model), none when the study has not run
    image_lines: tuple[str, ...] = ()  # their Markdown lines (the HTML report embeds them)


def _case(key, cols) -> str:
    fmt = {"model": "Model {}", "frequency_hz": "{} Hz", "load_N": "{} N"}
    return ", ".join(fmt[c].format(f"{v:g}" if isinstance(v, float) else v) for c, v in zip(cols, key))


def _flag(row) -> str:
    """What the reader must know of one index beside its value."""
    notes = []
    if "converged" in row and not bool(row["converged"]):
        notes.append("not converged: it moved between N/2 and N by more than its interval")
    if "consistent" in row and not bool(row["consistent"]):
        notes.append("inconsistent: S1 above ST beyond both intervals, or above 1")
    return "; " + "; ".join(notes) if notes else ""


def _left_out(excluded: pd.DataFrame | None, key: tuple, cols: list[str], output: str, g: pd.DataFrame,
              points: int | None) -> str:
    """The points left out of this output's indices, counted, with their reasons."""
    dropped = int(g["blocks_dropped"].max()) if "blocks_dropped" in g else 0
    if not dropped:
        return ""
    blocks = dropped + int(g["blocks_used"].max())
    text = f"{dropped} of {blocks} base samples left out"
    if excluded is not None and len(excluded):
        sel = excluded["output"] == output
        for c, v in zip(cols, key):
            if c in excluded:
                sel &= excluded[c] == v
        e = excluded[sel]
        reasons = "; ".join(f"{n} {r}" for r, n in e["reason"].value_counts().items())
        of = f" of {points}" if points else ""
        text = f"{len(e)}{of} points had no value ({reasons}), so {text}"
    return f" ({text}: the indices hold for the region with values)"


def findings(indices: pd.DataFrame, excluded: pd.DataFrame | None = None, points: int | None = None) -> list[str]:
    """One sentence per case and output, every number with its 95 % interval: the parameter with
    the largest total index (ST and S1), the next, the share of variance in interactions
    (1 - sum S1, with the bootstrap interval of the sum, ``sum_S1_conf``; without it, bounded by
    the sum of the S1 intervals), the parameters whose ST is negligible
    (upper end of its interval below :data:`NEGLIGIBLE`), and the points left out."""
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
        inter = 1.0 - float(g["S1"].sum())
        text = (f"{where + ': ' if where else ''}`{output}` is driven most by `{first.parameter}` "
                f"(ST {first.ST:.2f} ± {first.ST_conf:.2f}, S1 {first.S1:.2f} ± {first.S1_conf:.2f}"
                f"{'; its interval reaches 0: not resolved at this N' if first.ST - first.ST_conf <= 0 else ''}"
                f"{_flag(first)})")
        if second is not None:
            text += (f", then `{second.parameter}` (ST {second.ST:.2f} ± {second.ST_conf:.2f}, "
                     f"S1 {second.S1:.2f} ± {second.S1_conf:.2f}{_flag(second)})")
        if "sum_S1_conf" in g and g["sum_S1_conf"].notna().any():
            text += (f"; interactions carry {inter:.2f} ± {float(g['sum_S1_conf'].iloc[0]):.2f} of the variance "
                     f"(1 − ΣS1)")
        else:  # an indices.csv without the sum's own interval: the S1 intervals bound it
            text += (f"; interactions carry {inter:.2f} of the variance (1 − ΣS1; within ± "
                     f"{float(g['S1_conf'].sum()):.2f}, the sum of the S1 intervals, a conservative bound)")
        if null:
            text += f"; ST below {NEGLIGIBLE:g} (95 %) for {', '.join(f'`{p}`' for p in null)}"
        text += _left_out(excluded, key[:-1], cols, output, g, points)
        out.append(text + ".")
    return out


def checks(indices: pd.DataFrame) -> list[str]:
    """A sentence on the reliability checks (``converged``, ``consistent`` in indices.csv)."""
    parts = []
    if "converged" in indices:
        bad = indices[~indices["converged"].astype(bool)]
        named = ", ".join(f"{_case(tuple(r[c] for c in CASE if c in indices), [c for c in CASE if c in indices])}"
                          f" `{r.output}` / `{r.parameter}`" for _, r in bad.head(6).iterrows())
        parts.append(f"{len(indices) - len(bad)} of {len(indices)} indices converged: each moved from N/2 to N by "
                     f"no more than its 95 % interval" + (f"; not: {named}" if len(bad) else "")
                     + (f" and {len(bad) - 6} more" if len(bad) > 6 else ""))
    if "consistent" in indices:
        n = int((~indices["consistent"].astype(bool)).sum())
        parts.append(f"{n} with S1 above ST beyond both intervals or S1 above 1 (impossible values: noise at this N)")
    return [("Checks: " + "; ".join(parts) + ".")] if parts else []


def sensitivity_section(folder: str | Path, relative_to: str | Path | None = None) -> Section:
    """The section's Markdown from ``folder`` (where ``musclepipe sensitivity`` wrote); the
    figures' links are relative to ``relative_to`` (the report's folder) where they can be."""
    folder = Path(folder)
    csv = folder / "indices.csv"
    if not csv.is_file():
        return Section(f"## Sensitivity\n\nNot run here (no `{csv.parent.name}/indices.csv` beside the report): "
                       f"`{COMMAND}` writes it.\n")
    indices = pd.read_csv(csv)
    study = {}
    if (folder / "study.json").is_file():
        study = json.loads((folder / "study.json").read_text())
    excluded = None
    if (folder / "excluded.csv").is_file():
        try:
            excluded = pd.read_csv(folder / "excluded.csv")
        except pd.errors.EmptyDataError:  # written without a header: nothing left out
            excluded = None
    cfg = study.get("config", {})
    names = ", ".join(f"`{p[0]}` [{p[1]:.4g}, {p[2]:.4g}]" for p in cfg.get("parameters", []))
    method = cfg.get("method", "sobol")
    n_excl = study.get("excluded_points")
    head = (f"{'Sobol indices (Saltelli sampling, N = ' + str(cfg.get('samples')) + ')' if method == 'sobol' else 'Morris screening'}"
            f" of {study.get('points', '?')} points per case, {study.get('cases', '?')} cases "
            f"({study.get('sweep', {}).get('runs', '?')} runs, summaries only), each parameter uniform on {names}. "
            f"Intervals are 95 % bootstrap intervals; `{COMMAND}` wrote them"
            + (f"; {n_excl} (point, output) pairs had no value and are left out, counted below." if n_excl
               else "; every point had a value for every output." if n_excl == 0 else "."))
    figures = tuple(sorted(folder.glob("indices-model*.png"), key=lambda p: int(p.stem.removeprefix("indices-model"))
                           if p.stem.removeprefix("indices-model").isdigit() else 0))
    if not figures and (folder / "indices.png").is_file():
        figures = (folder / "indices.png",)
    lines = []
    for fig in figures:
        rel = fig
        if relative_to is not None and fig.resolve().is_relative_to(Path(relative_to).resolve()):
            rel = fig.resolve().relative_to(Path(relative_to).resolve())
        lines.append(f"![sensitivity indices, {fig.stem}]({rel})")
    body = findings(indices, excluded, study.get("points")) if method == "sobol" else _morris(indices)
    body += checks(indices)
    body += _no_pull(folder / "points.csv")
    md = "\n".join(["## Sensitivity", "", head, "", *[f"- {b}" for b in body], "", *lines, ""])
    return Section(md, figures, tuple(lines))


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
    body = s.markdown.replace("## Sensitivity\n", "", 1)
    for line in s.image_lines:
        body = body.replace(line, "")
    caption = ("Sobol indices of the thesis's quantities{}: first-order S1 and total ST per parameter, with 95 % "
               "bootstrap intervals, a row per output and a column per frequency; hatched bars: not converged "
               "between N/2 and N (`musclepipe sensitivity`).")
    figures = tuple((f, caption.format(f", Model {f.stem.removeprefix('indices-model')}"
                                       if f.stem.startswith("indices-model") else "")) for f in s.figures)
    return StudySection("Sensitivity", body.strip(), figures)
