"""reports/REPORT.md and a self-contained REPORT.html (the same Markdown rendered by markdown-it-py,
figures embedded as data URIs), laid out as a short paper: linked contents, summary, the Tables
5.1-5.5 comparison, the claims ledger, the findings, the figures in one section per model, each
with a numbered caption (what it shows, the thesis figure it redraws, what to see, computed:
:mod:`musclepipe.analysis.captions`), the study sections (:mod:`musclepipe.analysis.report_parts`),
provenance.  Every number in it is computed when the report is written, from the CSVs of the
stages before it where given and from the sweep dataset (``--data``) otherwise."""

from __future__ import annotations

import platform
from datetime import datetime, timezone
from importlib import metadata
from pathlib import Path

import pandas as pd

from musclepipe.analysis.captions import CAPTIONS_CSV
from musclepipe.analysis.markdown import table_lines
from musclepipe.analysis.report_parts import STUDY_SECTIONS, contents, figure_sections, html, study_sections
from musclepipe.analysis.runs import QUICK_RELEASE_CONFIG, THESIS_CONFIG, as_source
from musclepipe.analysis.stages import provenance_line
from musclepipe.analysis.sensitivity_section import sensitivity_study  # docs/sensitivity.md
from musclepipe.analysis.identify_design_section import identify_design_study  # docs/identify.md
from musclepipe.analysis.tables import KNOWN_DEVIATION, claims_frame, comparison_rows
from musclepipe.errors import InputError
from musclepipe.numerics.quantities import ending_point, saturation_point
from musclepipe.pipeline.io import write_bytes_atomic
from musclepipe.pipeline.provenance import git_state

#: The configs whose runs the report reads (the findings, and what no CSV gives).
REPORT_CONFIGS = (THESIS_CONFIG, QUICK_RELEASE_CONFIG)

PACKAGES = ("musclepipe", "numpy", "scipy", "pandas", "pyarrow", "numba", "dask", "matplotlib", "rerun-sdk", "typer",
            "markdown-it-py")


def _git() -> str:
    g = git_state()
    if g["commit"] is None:
        return "unknown"
    return g["commit"] + (" (dirty)" if g["dirty"] else "")


def findings(source=None) -> list[tuple[str, str]]:
    """The thesis's findings we report, each with numbers from the runs of ``source`` (a
    RunSource or a data directory swept with ``configs/thesis.toml``, default ``data``)."""
    src = as_source(source, REPORT_CONFIGS)
    s1 = saturation_point(src.frame(1, 100))
    s1g = saturation_point(src.frame(1, 100, overrides={"newtons_per_gram": 9.81e-3}))
    e80 = ending_point(src.frame(5, 80))
    prod = src.frame(7, 60, 5.0)
    integ = src.frame(7, 60, 5.0, reflex_phase="integrated")
    s5 = saturation_point(src.frame(5, 100))
    s5n = saturation_point(src.frame(5, 100, overrides={"spindle_pe_rest_length": 0.008, "spindle_se_rest_length": 0.002}))
    return [
        ("Gain", f"The thesis never prints its grams-to-newtons gain. With 9.81e-3 N/g Model 1 at 100 Hz saturates at "
                 f"{s1g:.4f} N ({100 * (s1g / 13.78 - 1):+.2f} % from Table 5.1's 13.78 N), with 0.01 N/g at {s1:.4f} N "
                 f"({100 * (s1 / 13.78 - 1):+.3f} %): the thesis used 0.01."),
        ("Typo in Table 5.4", f"Both ends fixed forces end = 40 - 2 sat / 1.5 mm. The thesis's 80 Hz cell (22.09 mm) is 0.86 mm "
                              f"off the 22.95 mm its own 12.79 N implies; we reproduce {e80:.3f} mm, consistent with the "
                              f"identity. Reported as inconsistent, not fitted."),
        ("Reflex-frequency artefact", f"The thesis drives the stimulus with sin(2 pi (f + Ia) t): a changing frequency times t, "
                                      f"whose phase jumps when Ia changes. Model 7 at 60 Hz, 5 N, 2 s: "
                                      f"{int(prod.stimulus_count.iloc[-1])} stimuli with that form against "
                                      f"{int(integ.stimulus_count.iloc[-1])} with the integrated phase "
                                      f"(`--reflex-phase integrated`)."),
        ("Model-5 ambiguity", f"The spindle blocks list natural lengths 8 mm and 2 mm while the text calls them slack lengths "
                              f"of 1 mm and 0.25 mm. Table 5.3 at 100 Hz: {s5:.4f} N with the slack reading (default), "
                              f"{s5n:.4f} N with the natural one; the thesis's 13.73 N is within 1.5 % of both."),
    ]


def paragraphs(text: str) -> list[str]:
    """A long finding as short paragraphs: split before each numbered point "(N) *..." of the
    text (the quick-release diagnosis), so that no paragraph runs on for a page."""
    import re

    return [p.strip() for p in re.split(r" (?=\(\d+\) \*)", text) if p.strip()]


def _md_table(df: pd.DataFrame) -> str:
    return "\n".join(table_lines(list(df.columns), df.itertuples(index=False)))


def _read_csv(path: Path, what: str, made_by: str) -> pd.DataFrame:
    if not Path(path).is_file():
        raise InputError(f"{what} {str(path)!r} not found; `{made_by}` writes it")
    return pd.read_csv(path, keep_default_na=False, na_values=[""])


def _comparison_frame(path: Path | None, src) -> pd.DataFrame:
    """From ``musclepipe compare``'s CSV when given, else from the runs of ``src``."""
    if path is None:
        rows = pd.DataFrame(comparison_rows(src))
    else:
        rows = _read_csv(path, "comparison", "musclepipe compare --data DIR --out FILE")
        rows["reason"] = rows["reason"].fillna("")
    return pd.DataFrame({
        "table": rows.table, "model": rows.model, "f (Hz)": rows.frequency_hz,
        "quantity": rows.quantity.str.replace("_", " ") + " (" + rows.unit + ")", "thesis": rows.thesis.map("{:g}".format),
        "reproduced": rows.reproduced.map("{:.4f}".format), "deviation": rows.deviation_pct.map("{:+.3f} %".format),
        "tolerance": rows.tolerance_pct.map("±{:.3f} %".format), "verdict": rows.verdict,
    }), rows


#: The studies' sections, each read from its output folder under the report's (None when it did not run).
DEFAULT_STUDIES = (sensitivity_study, identify_design_study)


def write_report(out: str | Path = "reports", figures_dir: str | Path | None = None, command: str = "", *,
                 comparison: str | Path | None = None, claims: str | Path | None = None,
                 quick_release: str | Path | None = None, data=None, studies=None) -> dict:
    """Write REPORT.md and REPORT.html into ``out``.

    comparison / claims: the CSVs of ``musclepipe compare`` and ``musclepipe tables --claims --csv``;
    quick_release: the folder where ``musclepipe quick-release --out DIR`` wrote its CSVs.  What is
    not given is computed from the runs of ``data`` (a data directory swept with ``configs/thesis.toml``
    and ``configs/quick-release.toml``, default ``data``, or a RunSource; slower, same numbers), and
    so are the findings.  studies: the study sections to add (default
    :data:`~musclepipe.analysis.report_parts.STUDY_SECTIONS`; each reads its files under ``out``).
    The figures' captions come from ``figures_dir/captions.csv`` (``musclepipe figures`` writes it).
    """
    out = Path(out)
    from musclepipe.analysis import quickrelease as qr

    src = as_source(data, REPORT_CONFIGS)
    comp, rows = _comparison_frame(None if comparison is None else Path(comparison), src)
    if claims is None:
        claims = claims_frame(src)
    else:
        claims = _read_csv(Path(claims), "claims ledger", "musclepipe tables --claims --csv FILE")
        claims["explanation"] = claims["explanation"].fillna("")
    if quick_release is None:
        qr_para = qr.diagnosis_paragraph(src=src)
    else:
        d = Path(quick_release)
        qr_para = qr.diagnosis_paragraph(_read_csv(d / qr.TABLE_CSV, "quick-release table", "musclepipe quick-release --out DIR"),
                                         _read_csv(d / qr.DIAGNOSIS_CSV, "quick-release diagnosis", "musclepipe quick-release --out DIR"), src)
    out.mkdir(parents=True, exist_ok=True)
    figures_dir = Path(figures_dir) if figures_dir is not None else out / "figures"
    versions = {}
    for p in PACKAGES:
        try:
            versions[p] = metadata.version(p)
        except metadata.PackageNotFoundError:
            versions[p] = "not installed"
    figs = {".".join(p.stem.split("_")[1:]): p for p in
            sorted(figures_dir.glob("fig_5_*.png"), key=lambda p: [int(x) for x in p.stem.split("_")[1:]])}
    cap_path = figures_dir / CAPTIONS_CSV
    captions = pd.read_csv(cap_path, dtype={"number": str}) if cap_path.is_file() else None
    fig_md, n_figs = figure_sections(figs, captions, out)
    notes = [f"- **{r.verdict}** Table {r.table}, {r.frequency_hz} Hz: {r.reason}" for r in rows.itertuples()
             if r.verdict in ("fail", "inconsistent", KNOWN_DEVIATION)]
    not_passing = claims[claims.verdict != "pass"]
    n_pass = int((rows.verdict == "pass").sum())
    body = [
        "## Summary",
        "",
        f"Zeren's nine Simulink Hill-type muscle models (MSc thesis, 2007) re-implemented and run again: "
        f"{n_pass} of the {len(rows)} cells of Tables 5.1-5.5 reproduce within their tolerance, "
        f"{int((claims.verdict == 'pass').sum())} of {len(claims)} claims of the thesis's text hold, and "
        f"{n_figs} of its chapter-5 figures are redrawn from the runs, each with what to see in it. "
        "Every number on this page is computed from the sweep dataset when the page is written.",
        "",
        "## Tables 5.1-5.5: thesis vs reproduced",
        "",
        _md_table(comp),
        "",
        *notes,
        "",
        f"{n_pass} of {len(rows)} cells pass, "
        f"{int((rows.verdict == 'fail').sum())} fail, {int((rows.verdict == 'inconsistent').sum())} inconsistent "
        f"(a thesis typo), {int((rows.verdict == KNOWN_DEVIATION).sum())} known deviation (outside its tolerance, "
        "pinned: it fails as soon as it drifts).",
        "",
        "## Claims ledger: the statements of chapter 5",
        "",
        "Each quantitative statement of the thesis's chapter 5 (collected in docs/spec.md §9), checked on the "
        "runs; `source` names the thesis section and figures it comes from.",
        "",
        _md_table(claims.drop(columns=["explanation"])),
        "",
        *[f"- `{r.name}` {r.verdict}: {r.explanation}" for r in not_passing.itertuples()],
        "",
        "## Findings",
        "",
        *[line for title, text in findings(src) for line in (f"**{title}.** {text}", "")],
        *[line for para in paragraphs(f"**Quick release.** {qr_para}") for line in (para, "")],
        "## Figures",
        "",
        "The thesis's chapter-5 figures, redrawn from the swept runs with its axes and units (dashed lines: the "
        "thesis's table values), by the model whose section of the thesis shows them.",
        "",
        *fig_md,
        *study_sections(out, [*DEFAULT_STUDIES, *STUDY_SECTIONS] if studies is None else studies, n_figs),
        "## Provenance",
        "",
        f"- commit: {_git()}; simulator version {src.frame(1, 100).attrs['musclepipe']['simulator_version']} "
        f"(of the runs in `{src.data}`)",
        f"- Python {platform.python_version()} on {platform.platform()}",
        "- packages: " + ", ".join(f"{k} {v}" for k, v in versions.items()),
        f"- commands: `make reproduce` = `musclepipe reproduce --out {out} --data {src.data}`, which runs, each stage "
        f"after the ones whose files it reads, two at a time: {provenance_line(str(src.data), str(out))}",
        "",
    ]
    md = [
        "# musclepipe report: Zeren (2007) reproduced",
        "",
        f"Written {datetime.now(timezone.utc).strftime('%Y-%m-%d %H:%M UTC')} by `{command or 'musclepipe report'}`.",
        "",
        "## Contents",
        "",
        *contents(body),
        "",
        *body,
    ]
    md_text = "\n".join(md)
    write_bytes_atomic(out / "REPORT.md", md_text.encode())  # whole or not at all, like every output
    write_bytes_atomic(out / "REPORT.html", html(md_text, out).encode())
    return {"md": out / "REPORT.md", "html": out / "REPORT.html", "figures": n_figs,
            "fails": int((rows.verdict == "fail").sum())}

