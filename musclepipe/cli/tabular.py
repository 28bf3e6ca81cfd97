"""Tables on the console: a rich table on a terminal, Markdown when piped or asked for.

Every command that prints a table (``params``, ``models``, ``tables``, ``compare``) takes
``--format auto|rich|markdown``.  ``auto`` (the default) draws a rich table when stdout is a
terminal and writes Markdown pipes when it is a file or a pipe: what a person reads, and what a
script, ``grep`` (Makefile ``wheel-check``) or a Markdown report takes, without a flag.
``tables`` already builds Markdown (:mod:`musclepipe.analysis.tables`): rich draws it.
"""

from __future__ import annotations

import enum
import re
import sys
from typing import Sequence

import typer


class Format(str, enum.Enum):
    auto = "auto"
    rich = "rich"
    markdown = "markdown"


FORMAT_OPTION_HELP = "table style: rich on a terminal, Markdown when piped (auto), or either always"


def format_option():
    return typer.Option(Format.auto, "--format", help=FORMAT_OPTION_HELP)


def use_rich(fmt: Format) -> bool:
    return fmt is Format.rich or (fmt is Format.auto and sys.stdout.isatty())


def _console(width: int | None = None):
    from rich.console import Console

    return Console(width=width) if not sys.stdout.isatty() and width else Console()


def markdown_table(columns: Sequence[str], rows: Sequence[Sequence[object]]) -> str:
    """Pipe-table Markdown; a ``|`` inside a cell is escaped."""
    def cell(v: object) -> str:
        return str(v).replace("|", "\\|").replace("\n", " ")

    lines = ["| " + " | ".join(columns) + " |", "|" + "|".join("---" for _ in columns) + "|"]
    lines += ["| " + " | ".join(cell(v) for v in r) + " |" for r in rows]
    return "\n".join(lines) + "\n"


def markdown_rows(text: str) -> list[list[str]]:
    """The body rows of the pipe tables in ``text`` (what :func:`markdown_table` writes), as
    lists of cells, headers left out: for scripts and tests that read a command's piped output."""
    def is_row(ln: str) -> bool:
        return ln.startswith("|") and ln.endswith("|")

    def is_rule(ln: str) -> bool:
        return is_row(ln) and set(ln) <= set("|-: ")

    lines = [ln.strip() for ln in text.splitlines()] + [""]
    return [[c.strip().replace("\\|", "|") for c in re.split(r"(?<!\\)\|", ln[1:-1])]
            for ln, nxt in zip(lines, lines[1:]) if is_row(ln) and not is_rule(ln) and not is_rule(nxt)]


def emit_table(title: str, columns: Sequence[str], rows: Sequence[Sequence[object]], fmt: Format,
               width: int = 160) -> None:
    """Print ``rows`` under ``columns``: a rich table or Markdown (with ``title`` as a heading)."""
    if not use_rich(fmt):
        typer.echo(f"## {title}\n\n" + markdown_table(columns, rows), nl=False)
        return
    from rich.table import Table

    table = Table(title=title)
    for c in columns:
        table.add_column(c)
    for r in rows:
        table.add_row(*(str(v) for v in r))
    _console(width).print(table)


def emit_markdown(text: str, fmt: Format) -> None:
    """Markdown text (headings, tables) drawn by rich, or written as it is."""
    if not use_rich(fmt):
        typer.echo(text, nl=False)
        return
    from rich.markdown import Markdown

    _console(160).print(Markdown(text))
