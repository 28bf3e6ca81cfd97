"""Markdown pipe tables: the one writer (:func:`markdown_table`) of every table the report, the
tables, the quick-release notes and the CLI print, and its reader (:func:`markdown_rows`).

A leaf (standard library only), so that every layer from ``analysis`` up may import it.
Not pandas's ``DataFrame.to_markdown``: it needs tabulate (not a dependency) and pads cells.
"""

from __future__ import annotations

import re
from typing import Callable, Iterable, Sequence

#: The rule under the header for each alignment: left, right, centre, or none (``---``).
_RULES = {None: "---", "left": ":---", "right": "---:", "center": ":---:"}


def escape(value: object) -> str:
    """``str(value)`` fit for one cell: a ``|`` escaped, a line break made a space."""
    return str(value).replace("|", "\\|").replace("\n", " ")


def table_lines(columns: Sequence[str], rows: Iterable[Sequence[object]], cell: Callable[[object], str] = escape,
                align: Sequence[str | None] | None = None) -> list[str]:
    """The lines of a pipe table: the header (``columns`` as they are), the rule, then one line
    per row with each value written by ``cell``.  ``align``: per column ``"left"``, ``"right"``,
    ``"center"`` or None (the default rule ``---``)."""
    rules = [_RULES[a] for a in (align or [None] * len(columns))]
    if len(rules) != len(columns):
        raise ValueError(f"{len(rules)} alignments for {len(columns)} columns")
    return ["| " + " | ".join(columns) + " |", "|" + "|".join(rules) + "|",
            *("| " + " | ".join(cell(v) for v in row) + " |" for row in rows)]


def markdown_table(columns: Sequence[str], rows: Iterable[Sequence[object]], cell: Callable[[object], str] = escape,
                   align: Sequence[str | None] | None = None) -> str:
    """:func:`table_lines` as one text ending in a newline."""
    return "\n".join(table_lines(columns, rows, cell, align)) + "\n"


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
