"""reports/REPORT.md and REPORT.html: every table cell, every claim, the findings with numbers,
the figures (embedded in the HTML) and provenance, from the session's swept dataset.  The HTML is read back as a browser would
show it (stdlib html.parser): its sections, table cells and findings must hold the numbers of
fresh runs, and no Markdown may be left unrendered in its visible text."""

import base64
import re
from html.parser import HTMLParser

import pytest

from musclepipe.analysis.claims import CLAIMS, KNOWN_FAILURES
from musclepipe.analysis.figures import FIGURES, render
from musclepipe.analysis.report import write_report
from musclepipe.numerics.quantities import saturation_point
from musclepipe.numerics.solve import simulate

BLOCKS = {"p", "li", "h1", "h2", "h3", "h4", "td", "th", "pre", "blockquote"}
SECTIONS = ["Tables 5.1-5.5: thesis vs reproduced", "Claims ledger (SPEC §9)", "Findings", "Sensitivity", "Figures", "Provenance"]
FINDINGS = ["Gain.", "Typo in Table 5.4.", "Reflex-frequency artefact.", "Model-5 ambiguity.", "Quick release."]


class Page(HTMLParser):
    """What a reader sees: the text of each block element (tag, text), the tables as lists of
    rows of cell texts, the <strong>/<em>/<code> texts and the image sources."""

    def __init__(self, page: str):
        super().__init__(convert_charrefs=True)
        self.blocks: list[list] = []  # [tag, text]
        self.tables: list[list[list[str]]] = []
        self.inline: dict[str, list[str]] = {"strong": [], "em": [], "code": []}
        self.images: list[str] = []
        self._hidden = 0  # inside <head>/<style>/<script>
        self._open: list[list] = []  # inline elements being read: [tag, text]
        self._in_cell = False
        self.feed(page)
        self.close()

    def handle_starttag(self, tag, attrs):
        if tag in ("head", "style", "script"):
            self._hidden += 1
        elif tag in BLOCKS:
            self.blocks.append([tag, ""])
            if tag in ("td", "th"):
                self.tables[-1][-1].append("")
                self._in_cell = True
        elif tag == "table":
            self.tables.append([])
        elif tag == "tr":
            self.tables[-1].append([])
        elif tag in self.inline:
            self._open.append([tag, ""])
        elif tag == "img":
            self.images.append(dict(attrs)["src"])

    def handle_endtag(self, tag):
        if tag in ("head", "style", "script"):
            self._hidden -= 1
        elif tag in ("td", "th"):
            self._in_cell = False
        elif tag in self.inline and self._open and self._open[-1][0] == tag:
            self.inline[tag].append(self._open.pop()[1])

    def handle_data(self, data):
        if self._hidden or not self.blocks:
            return
        self.blocks[-1][1] += data
        for el in self._open:
            el[1] += data
        if self._in_cell:
            self.tables[-1][-1][-1] += data

    def texts(self, tag: str) -> list[str]:
        return [text.strip() for t, text in self.blocks if t == tag]


def literal_markdown(page: str) -> list[str]:
    """Markdown left as text in the visible page: emphasis stars, backticks, link or image
    syntax, list or heading markers at the start of a block, table pipes."""
    found = []
    for tag, text in Page(page).blocks:
        for mark in ("**", "`", "](", "|"):
            if mark in text:
                found.append(f"{mark!r} in <{tag}>: {text.strip()[:80]}")
        for line in text.splitlines():
            if re.match(r"\s*([-*+] |#{1,6} )", line):
                found.append(f"marker in <{tag}>: {line.strip()[:80]}")
    return found


def test_the_literal_markdown_check_finds_what_a_home_made_converter_leaves():
    """The page the converter before markdown-it-py wrote: paragraphs holding the raw lines."""
    raw = ("<h2>Findings</h2><p>- **Gain.** with `--reflex-phase integrated`</p><p># title</p>"
           "<p>| a | b |</p><p>![fig](figures/fig.png)</p>")
    found = literal_markdown(raw)
    for mark in ("'**'", "'`'", "'|'", "']('", "marker in <p>: - ", "marker in <p>: # "):
        assert any(f.startswith(mark) for f in found), (mark, found)
    assert literal_markdown("<p><strong>Gain.</strong> a - b, x # y</p><ul><li>one</li></ul>") == []


@pytest.fixture(scope="module")
def report(tmp_path_factory, source):
    out = tmp_path_factory.mktemp("report")
    figs = out / "figures"
    render(next(f for f in FIGURES if f.number == "5.1"), figs, source)
    r = write_report(out, figs, command="pytest", data=source)
    return r, r["md"].read_text(), r["html"].read_text()


def test_report_markdown_holds_tables_claims_findings_figures_provenance(report):
    _, md, _ = report
    assert md.count("| 5.") == 25  # every cell of Tables 5.1-5.5
    assert "| inconsistent |" in md and "| fail |" in md
    for c in CLAIMS:
        assert f"| {c.name} |" in md
    for title in FINDINGS:
        assert f"**{title}**" in md
    m = re.search(r"(\d+) stimuli with that form against (\d+) with the integrated", md)
    assert m and int(m.group(1)) != int(m.group(2))  # the artefact, measured
    assert "![fig_5_1](figures/fig_5_1.png)" in md and "commit:" in md and "numba" in md


def test_report_html_has_no_literal_markdown(report):
    _, _, page = report
    assert literal_markdown(page) == []


def test_report_html_sections_tables_and_numbers(report):
    r, _, page = report
    p = Page(page)
    assert p.texts("h1") == ["musclepipe report: Zeren (2007) reproduced"]
    assert p.texts("h2") == SECTIONS
    comparison, claims = p.tables
    assert comparison[0] == ["table", "model", "f (Hz)", "quantity", "thesis", "reproduced", "deviation",
                             "tolerance", "verdict"]
    cells = {(row[0], row[2]): row for row in comparison[1:]}
    assert len(cells) == 25
    # Table 5.1, 100 Hz from a fresh run; the verdicts the thesis comparison is known to give
    assert cells[("5.1", "100")][5] == f"{saturation_point(simulate(1, 100)):.4f}"
    assert cells[("5.4", "80")][8] == "inconsistent" and cells[("5.5", "60")][8] == "known_deviation"
    assert sum(row[8] == "pass" for row in comparison[1:]) == 23
    verdicts = {row[0]: row[-1] for row in claims[1:]}
    assert verdicts == {c.name: "fail" if c.name in KNOWN_FAILURES else "pass" for c in CLAIMS}
    findings = [li for li in p.texts("li") if li.startswith(tuple(FINDINGS))]
    assert [next(t for t in FINDINGS if li.startswith(t)) for li in findings] == FINDINGS  # one item each, in order
    gain = saturation_point(simulate(1, 100, overrides={"newtons_per_gram": 9.81e-3}))
    assert f"saturates at {gain:.4f} N" in findings[0]
    assert set(FINDINGS) <= set(p.inline["strong"]) and "Diagnosis." in p.inline["strong"]
    assert "Force-length:" in p.inline["em"] and "--reflex-phase integrated" in p.inline["code"]
    # the figure is embedded: its data URI holds the PNG's bytes
    assert r["figures"] == 1 and len(p.images) == 1
    head, b64 = p.images[0].split(",", 1)
    assert head == "data:image/png;base64"
    assert base64.b64decode(b64) == (r["md"].parent / "figures" / "fig_5_1.png").read_bytes()
    assert any(t.startswith("commit:") for t in p.texts("li"))


def test_report_from_the_pipeline_csvs_says_what_the_dataset_says(tmp_path, source):
    """`make reproduce` hands the report the CSVs of compare, tables --claims and quickrelease."""
    import pandas as pd

    from musclepipe.analysis import quickrelease as qr
    from musclepipe.analysis.tables import claims_frame, comparison_rows

    pd.DataFrame(comparison_rows(source)).to_csv(tmp_path / "comparison.csv", index=False)
    claims_frame(source).to_csv(tmp_path / "claims.csv", index=False)
    qr.write_report(tmp_path, source)
    fresh = write_report(tmp_path / "fresh", tmp_path / "none", command="pytest", data=source)["md"].read_text()
    piped = write_report(tmp_path / "piped", tmp_path / "none", command="pytest", comparison=tmp_path / "comparison.csv",
                         claims=tmp_path / "claims.csv", quick_release=tmp_path, data=source)["md"].read_text()
    body = lambda md: md.split("## Provenance")[0].split("\n", 3)[3]  # noqa: E731 (drop the time stamp)
    assert body(piped) == body(fresh)


def test_report_with_a_missing_csv_is_a_one_line_error(tmp_path):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "musclepipe.cli.main", "report", "--out", str(tmp_path),
                        "--comparison", str(tmp_path / "nope.csv")], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "musclepipe compare" in r.stderr
    assert not (tmp_path / "REPORT.md").exists()
