"""Tables on the console: a rich table on a terminal, Markdown when piped or asked for.

Every command that prints a table (``params``, ``models``, ``tables``, ``compare``) takes
``--format auto|rich|markdown``.  ``auto`` (the default) draws a rich table when stdout is a
terminal and writes Markdown pipes when it is a file or a pipe: what a person reads, and what a
script, ``grep`` (Makefile ``wheel-check``) or a Markdown report takes, without a flag.
``tables`` already builds Markdown (:mod:`musclepipe.analysis.tables`): rich draws it.
"""

from __future__ import annotations

import enum
import sys
from typing import Sequence

import typer

from musclepipe.analysis.markdown import markdown_rows, markdown_table  # noqa: F401 (markdown_rows: for scripts and tests)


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
