"""reports/REPORT.md and REPORT.html: every table cell, every claim, the findings with numbers,
the figures (embedded in the HTML) and provenance."""

import re

from musclepipe.claims import CLAIMS
from musclepipe.figures import FIGURES, render
from musclepipe.report import write_report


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
