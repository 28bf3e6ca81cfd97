"""reports/REPORT.md and REPORT.html: every table cell, every claim, the findings with numbers,
the figures (embedded in the HTML) and provenance, from the session's swept dataset.  The HTML is read back as a browser would
show it (stdlib html.parser): its sections, table cells and findings must hold the numbers of
fresh runs, and no Markdown may be left unrendered in its visible text."""

import base64
import re
from html.parser import HTMLParser

import pandas as pd
import pytest

from musclepipe.analysis.captions import CAPTIONS_CSV, captions_frame
from musclepipe.analysis.claims import CLAIMS, KNOWN_DEVIATIONS
from musclepipe.analysis.figures import FIGURES, QUICK_RELEASE_FIGURES, render
from musclepipe.analysis.report import write_report
from musclepipe.numerics.quantities import saturation_point
from musclepipe.numerics.solve import simulate

BLOCKS = {"p", "li", "h1", "h2", "h3", "h4", "td", "th", "pre", "blockquote"}
SECTIONS = ["Contents", "Summary", "Tables 5.1-5.5: thesis vs reproduced", "Claims ledger: the statements of chapter 5", "Findings",
            "Figures", "Provenance"]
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


#: The figures the report fixture draws: two of Model 1's section, Fig 5.19 of Model 2's.
DRAWN = ("5.1", "5.4", "5.19")


@pytest.fixture(scope="module")
def report(tmp_path_factory, source):
    out = tmp_path_factory.mktemp("report")
    figs = out / "figures"
    drawn = [f for f in FIGURES if f.number in DRAWN]
    for f in drawn:
        render(f, figs, source)
    captions_frame(drawn, source, quick_release=False).to_csv(figs / CAPTIONS_CSV, index=False)
    r = write_report(out, figs, command="pytest", data=source)
    return r, r["md"].read_text(), r["html"].read_text()


def test_report_markdown_holds_tables_claims_findings_figures_provenance(report):
    _, md, _ = report
    assert md.count("| 5.") == 25  # every cell of Tables 5.1-5.5
    assert "| inconsistent |" in md and "| fail |" not in md  # a known deviation is not a failure
    assert next(line for line in md.splitlines() if line.startswith("| m7_5N_ia_by_frequency |")).endswith(
        "| known_deviation |")
    for c in CLAIMS:
        assert f"| {c.name} |" in md
    for title in FINDINGS:
        assert f"**{title}**" in md
    m = re.search(r"(\d+) stimuli with that form against (\d+) with the integrated", md)
    assert m and int(m.group(1)) != int(m.group(2))  # the artefact, measured
    assert "![Figure 1](figures/fig_5_1.png)" in md and "commit:" in md and "numba" in md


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
    assert verdicts == {c.name: "known_deviation" if c.name in KNOWN_DEVIATIONS else "pass" for c in CLAIMS}
    findings = [para for para in p.texts("p") if para.startswith(tuple(FINDINGS))]
    assert [next(t for t in FINDINGS if f.startswith(t)) for f in findings] == FINDINGS  # one paragraph each, in order
    gain = saturation_point(simulate(1, 100, overrides={"newtons_per_gram": 9.81e-3}))
    assert f"saturates at {gain:.4f} N" in findings[0]
    assert set(FINDINGS) <= set(p.inline["strong"]) and "Diagnosis." in p.inline["strong"]
    assert "Force-length:" in p.inline["em"] and "--reflex-phase integrated" in p.inline["code"]
    # the figures are embedded: their data URIs hold the PNGs' bytes
    assert r["figures"] == len(DRAWN) and len(p.images) == len(DRAWN)
    head, b64 = p.images[0].split(",", 1)
    assert head == "data:image/png;base64"
    assert base64.b64decode(b64) == (r["md"].parent / "figures" / "fig_5_1.png").read_bytes()
    assert any(t.startswith("commit:") for t in p.texts("li"))


@pytest.mark.slow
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
    from conftest import cli_in_process

    r = cli_in_process("report", "--out", str(tmp_path), "--comparison", str(tmp_path / "nope.csv"))
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "musclepipe compare" in r.stderr
    assert not (tmp_path / "REPORT.md").exists()


class Anchors(HTMLParser):
    """The ids of the headings and the hrefs of the links of a page."""

    def __init__(self, page: str):
        super().__init__()
        self.ids, self.hrefs = {}, []
        self._heading = None
        self.feed(page)

    def handle_starttag(self, tag, attrs):
        a = dict(attrs)
        if tag in ("h2", "h3") and "id" in a:
            self._heading = a["id"]
            self.ids[a["id"]] = ""
        elif tag == "a":
            self.hrefs.append(a.get("href", ""))

    def handle_endtag(self, tag):
        if tag in ("h2", "h3"):
            self._heading = None

    def handle_data(self, data):
        if self._heading:
            self.ids[self._heading] += data


def test_report_opens_with_linked_contents_of_every_section(report):
    _, _, page = report
    a = Anchors(page)
    headings = [h for h in a.ids.values() if h != "Contents"]
    assert headings[:2] == ["Summary", "Tables 5.1-5.5: thesis vs reproduced"]
    assert "Model 1: isometric contraction" in headings and "Model 2: force-velocity" in headings
    links = [h for h in a.hrefs if h.startswith("#")]
    # one link per heading but Contents itself, in page order, each to a heading's id
    assert [h[1:] for h in links] == [i for i, text in a.ids.items() if text != "Contents"]
    assert page.index(">Contents<") < page.index(">Summary<")


def test_every_figure_has_a_numbered_caption_in_its_models_section(report):
    _, md, _ = report
    caps = re.findall(r"^\*\*Figure (\d+)\.\*\* (.+)$", md, flags=re.M)
    assert [int(n) for n, _ in caps] == list(range(1, len(DRAWN) + 1))
    for (_, text), number in zip(caps, DRAWN):
        assert f"redraws thesis Fig. {number}." in text
    m1, m2 = md.index("### Model 1: isometric contraction"), md.index("### Model 2: force-velocity")
    assert m1 < md.index("fig_5_1.png") < md.index("fig_5_4.png") < m2 < md.index("fig_5_19.png")
    # Fig 5.4's sentence: the b = 0 run's ripple, from its run
    assert re.search(r"ripples by [0-9.]+ N peak to peak \(b = 0\)", caps[1][1])


def test_fig_5_19_caption_says_how_low_the_ce_goes_and_why(report, source):
    """The computed sentence matches the runs: the frequencies whose CE length passes below 0 mm,
    the lowest length, and the PE balance L = Lo_pe - mean F_ce / k_pe that explains it (docs/spec.md §1:
    PE 196 N/m, natural length 40 mm; Model 2 has no force-length relation)."""
    _, md, _ = report
    text = re.search(r"^\*\*Figure 3\.\*\* (.+)$", md, flags=re.M).group(1)
    runs = {f: source.frame(2, f, 0.0, duration=5.0) for f in (20, 40, 60, 80, 100)}
    below = [f for f, df in runs.items() if df.ce_length_mm.min() < 0]
    assert below == [60, 80, 100]  # docs/spec.md §10: below 0 mm at 60, 80 and 100 Hz
    lowest = min(runs, key=lambda f: runs[f].ce_length_mm.min())
    assert f"below 0 mm at 100 Hz, 80 Hz and 60 Hz (lowest {runs[lowest].ce_length_mm.min():.1f} mm at {lowest} Hz)" in text
    last = runs[100][runs[100].time_s >= 4.0]
    predicted = 40.0 - last.ce_force_N.mean() / 196.0 * 1e3
    assert f"resting length of {predicted:.1f} mm" in text
    assert f"the run's mean there is {last.ce_length_mm.mean():.1f} mm" in text
    assert abs(predicted - last.ce_length_mm.mean()) < 1.0  # the explanation holds: PE balances the CE
    assert "no force-length relation" in text


@pytest.mark.slow
def test_the_figures_command_writes_the_captions_the_report_reads(tmp_path, swept):
    """`musclepipe figures` (as `make reproduce` runs it) leaves captions.csv beside the PNGs, one
    row per catalogue figure, so the report numbers and captions each figure in its model section."""
    from typer.testing import CliRunner

    from musclepipe.cli.main import app

    out = tmp_path / "figures"
    r = CliRunner().invoke(app, ["figures", "--data", str(swept), "--out", str(out)])
    assert r.exit_code == 0, r.output
    caps = pd.read_csv(out / CAPTIONS_CSV, dtype={"number": str})
    assert set(caps["number"]) == {f.number for f in FIGURES} | set(QUICK_RELEASE_FIGURES)
    assert caps["sentence"].str.len().min() > 20  # a computed sentence for every figure


def _findings_paragraphs(page: str) -> list[str]:
    body = page.split(">Findings</h2>", 1)[1].split("<h2", 1)[0]
    return [t for t in Page(f"<body>{body}</body>").texts("p") if t]


def test_the_findings_are_short_paragraphs(report):
    """No finding runs on: the quick release's diagnosis is split at its numbered points."""
    _, _, page = report
    paras = _findings_paragraphs(page)
    assert len(paras) >= len(FINDINGS) + 3  # the quick release in several
    assert max(len(t) for t in paras) <= 1000, sorted(len(t) for t in paras)
    assert any(t.startswith("(1) Force-length:") for t in paras) and any(t.startswith("(3) Filter lag:") for t in paras)


def test_the_page_fits_a_phone(report):
    _, _, page = report
    head = page.split("</head>", 1)[0]
    assert "<meta name='viewport' content='width=device-width, initial-scale=1'>" in head
    assert "overflow-x:auto" in head.split("table{", 1)[1].split("}", 1)[0]  # a wide table scrolls, not cut off


def test_a_figure_wider_than_the_column_takes_the_window_width(tmp_path):
    from matplotlib.figure import Figure

    from musclepipe.analysis.report_parts import WIDE_PX, html, png_width

    for name, inches in (("wide.png", 20), ("narrow.png", 7.5)):
        f = Figure(figsize=(inches, 3), dpi=100)
        f.subplots().plot([0, 1])
        f.savefig(tmp_path / name)
    assert png_width(tmp_path / "wide.png") == 2000 > WIDE_PX >= png_width(tmp_path / "narrow.png")
    page = html("![a](wide.png)\n\n![b](narrow.png)\n", tmp_path)
    imgs = re.findall(r"<img [^>]*>", page)
    assert len(imgs) == 2 and 'class="wide"' in imgs[0] and "class" not in imgs[1]
    assert "img.wide{max-width:none;width:calc(100vw - 24px)" in page


def test_the_provenance_names_every_command_of_reproduce(report):
    from musclepipe.analysis.stages import STAGES

    r, md, _ = report
    line = next(ln for ln in md.splitlines() if ln.startswith("- commands:"))
    out, data = r["md"].parent, line.split("--data ", 1)[1].split("`", 1)[0]
    for stage in STAGES:
        assert f"`musclepipe {' '.join(stage.argv(data, str(out)))}`" in line, stage.name
    assert "musclepipe sensitivity " in line and "musclepipe identify-design " in line
    assert "SPEC" not in md
