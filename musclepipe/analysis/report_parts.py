"""The parts of REPORT.md that make it a document: the linked contents, the figure sections
(one per model, every figure with a numbered caption), the study sections and the HTML page.

Study sections (the hook).  A study (``musclepipe.studies``: sensitivity, fv identification, ...)
writes its files under the reports folder; the report adds a section for it through a function
``section(out: Path) -> StudySection | None`` listed in :data:`STUDY_SECTIONS` (or passed to
``write_report(studies=[...])``).  The function only reads the study's output files under
``out`` and returns None when they are not there (the study did not run), so the report never
runs a study.  Its figures are numbered on from the chapter-5 figures and embedded in the HTML.
"""

from __future__ import annotations

import base64
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import pandas as pd

from musclepipe.model.catalogue import get_model


@dataclass(frozen=True)
class StudySection:
    """A section a study adds: its heading, its Markdown (paragraphs, tables, lists, without a
    heading of level 1 or 2) and its figures as (PNG path, caption) pairs, shown after the text
    with numbered captions."""
    title: str
    markdown: str
    figures: tuple[tuple[Path, str], ...] = field(default_factory=tuple)


#: The study sections the report adds by default, in order (appended to by the studies at
#: integration: each a function ``(reports folder) -> StudySection | None`` that reads files only).
STUDY_SECTIONS: list[Callable[[Path], "StudySection | None"]] = []


def slug(title: str) -> str:
    """A heading's anchor as GitHub makes it (so the contents link on GitHub and in the HTML):
    lower case, punctuation other than - and _ dropped, spaces -> -."""
    s = re.sub(r"[^\w\- ]", "", title.strip().lower())
    return s.replace(" ", "-")


def contents(md: list[str]) -> list[str]:
    """A nested, linked list of the ## and ### headings of ``md``."""
    out = []
    for line in md:
        m = re.match(r"(##|###) (.+)$", line)
        if m:
            indent = "  " * (len(m.group(1)) - 2)
            out.append(f"{indent}- [{m.group(2)}](#{slug(m.group(2))})")
    return out


def _link(path: Path, out: Path) -> str:
    path = Path(path)
    try:
        return path.resolve().relative_to(out.resolve()).as_posix()
    except ValueError:
        return path.as_posix()


def _figure(n: int, png: Path, out: Path, text: str) -> list[str]:
    return [f"![Figure {n}]({_link(png, out)})", "", f"**Figure {n}.** {text}", ""]


def figure_sections(pngs: dict[str, Path], captions: pd.DataFrame | None, out: Path) -> tuple[list[str], int]:
    """``### Model N: name`` sections holding the chapter-5 figures present (``pngs``: thesis number
    -> PNG), each with its numbered caption: what it shows, the thesis figure it redraws, the
    computed sentence from ``captions`` (rows of :func:`musclepipe.analysis.captions.captions_frame`).
    Returns the lines and the number of figures."""
    rows = {} if captions is None else {str(r.number): r for r in captions.itertuples()}
    by_model: dict[int, list[str]] = {}
    for number in pngs:
        r = rows.get(number)
        by_model.setdefault(int(r.model) if r is not None else 0, []).append(number)
    md, n = [], 0
    for model in sorted(by_model):
        md += [f"### Model {model}: {get_model(model).name}" if model else "### Other figures", ""]
        for number in by_model[model]:
            n += 1
            r = rows.get(number)
            what = f"{r.shows}; redraws thesis Fig. {number}. {r.sentence}" if r is not None else \
                f"Redraws thesis Fig. {number} (no caption file: `musclepipe figures` writes one)."
            md += _figure(n, pngs[number], out, what)
    return md, n


def study_sections(out: Path, studies, first_figure: int) -> list[str]:
    """The ``## title`` sections of the studies whose files are under ``out``."""
    md, n = [], first_figure
    for fn in studies:
        s = fn(out)
        if s is None:
            continue
        md += [f"## {s.title}", "", s.markdown.strip(), ""]
        for png, text in s.figures:
            n += 1
            md += _figure(n, png, out, text)
    return md


#: The HTML page's whole stylesheet (inline, so that REPORT.html is one self-contained file).
STYLE = ("body{font-family:sans-serif;max-width:960px;margin:auto;padding:0 12px;line-height:1.45} "
         # a table wider than the screen scrolls inside itself instead of being cut off
         "table{border-collapse:collapse;font-size:12px;margin:8px 0;display:block;overflow-x:auto;max-width:100%} "
         "td,th{border:1px solid #ccc;padding:2px 6px} "
         # a figure drawn wider than the text column (many panels) takes the window's width
         "img.wide{max-width:none;width:calc(100vw - 24px);position:relative;left:50%;transform:translateX(-50%)} "
         "th{background:#f0f0f0} code{font-size:90%;background:#f4f4f4;padding:0 2px} "
         "img{display:block;max-width:100%;margin:12px auto 4px} h2{border-bottom:1px solid #ddd;margin-top:2em} "
         "img+br,p:has(> img)+p{font-size:92%}")


#: A figure wider than this (pixels, about twice the 960 px text column) is shown at the window's
#: width (``img.wide``) rather than shrunk into the column, where its panels would be unreadable.
WIDE_PX = 1600


def png_width(png: Path) -> int:
    """The width in pixels a PNG's header gives (0 for a file that is not a PNG)."""
    head = Path(png).read_bytes()[:24]
    return int.from_bytes(head[16:20], "big") if head[:8] == b"\x89PNG\r\n\x1a\n" else 0


def _data_uri(png: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(Path(png).read_bytes()).decode()


def html(md_text: str, base: Path) -> str:
    """The Markdown rendered by markdown-it-py (CommonMark and pipe tables; raw HTML in the text is
    escaped, not passed through), headings given the ids :func:`slug` makes (the contents' links),
    local images embedded as data URIs (``base``: the folder their paths are relative to), in a page
    with the inline :data:`STYLE`."""
    from markdown_it import MarkdownIt

    md = MarkdownIt("commonmark", {"html": False}).enable("table")
    tokens = md.parse(md_text)
    for i, tok in enumerate(tokens):
        if tok.type == "heading_open":
            tok.attrSet("id", slug("".join(c.content for c in tokens[i + 1].children or [])))
        for child in tok.children or []:
            src = child.attrGet("src") if child.type == "image" else None
            if src and not src.startswith("data:") and (base / src).is_file():
                if png_width(base / src) > WIDE_PX:
                    child.attrSet("class", "wide")
                child.attrSet("src", _data_uri(base / src))
    body = md.renderer.render(tokens, md.options, {})
    return ("<!doctype html><html><head><meta charset='utf-8'>"
            "<meta name='viewport' content='width=device-width, initial-scale=1'><title>musclepipe report</title>"
            f"<style>{STYLE}</style></head><body>{body}</body></html>")
