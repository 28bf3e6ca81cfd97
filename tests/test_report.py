"""reports/REPORT.md and REPORT.html: every table cell, every claim, the findings with numbers,
the figures (embedded in the HTML) and provenance."""

import re

from musclepipe.analysis.claims import CLAIMS
from musclepipe.analysis.figures import FIGURES, render
from musclepipe.analysis.report import write_report


def test_report_holds_tables_claims_findings_figures_provenance(tmp_path):
    figs = tmp_path / "figures"
    render(next(f for f in FIGURES if f.number == "5.1"), figs)
    r = write_report(tmp_path, figs, command="pytest")
    md = r["md"].read_text()
    assert md.count("| 5.") == 25  # every cell of Tables 5.1-5.5
    assert "| inconsistent |" in md and "| fail |" in md
    for c in CLAIMS:
        assert f"| {c.name} |" in md
    for title in ("Gain", "Typo in Table 5.4", "Reflex-frequency artefact", "Model-5 ambiguity", "Quick release"):
        assert f"**{title}.**" in md
    m = re.search(r"(\d+) stimuli with that form against (\d+) with the integrated", md)
    assert m and int(m.group(1)) != int(m.group(2))  # the artefact, measured
    assert "![fig_5_1]" in md and "commit:" in md and "numba" in md
    page = r["html"].read_text()
    assert page.count("<img") == 1 and "data:image/png;base64," in page and page.count("<table") == 2


def test_report_from_the_pipeline_csvs_says_what_fresh_runs_say(tmp_path):
    """`make reproduce` hands the report the CSVs of compare, tables --claims and quickrelease."""
    import pandas as pd

    from musclepipe.analysis import quickrelease as qr
    from musclepipe.analysis.tables import claims_frame, comparison_rows

    pd.DataFrame(comparison_rows()).to_csv(tmp_path / "comparison.csv", index=False)
    claims_frame().to_csv(tmp_path / "claims.csv", index=False)
    qr.write_report(tmp_path)
    fresh = write_report(tmp_path / "fresh", tmp_path / "none", command="pytest")["md"].read_text()
    piped = write_report(tmp_path / "piped", tmp_path / "none", command="pytest", comparison=tmp_path / "comparison.csv",
                         claims=tmp_path / "claims.csv", quick_release=tmp_path)["md"].read_text()
    body = lambda md: md.split("## Provenance")[0].split("\n", 3)[3]  # noqa: E731 (drop the time stamp)
    assert body(piped) == body(fresh)


def test_report_with_a_missing_csv_is_a_one_line_error(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "musclepipe.cli.main", "report", "--out", str(tmp_path),
                        "--comparison", str(tmp_path / "nope.csv")], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "musclepipe compare" in r.stderr
    assert not (tmp_path / "REPORT.md").exists()
