"""The one Markdown-table writer (musclepipe.analysis.markdown) and its reader."""

import pytest

from musclepipe.analysis.markdown import markdown_rows, markdown_table, table_lines


def test_table_lines_are_header_rule_and_one_line_per_row():
    assert table_lines(["a", "b"], [(1, 2.5), ("x", None)]) == [
        "| a | b |", "|---|---|", "| 1 | 2.5 |", "| x | None |"]
    assert markdown_table(["a"], [(1,)]) == "| a |\n|---|\n| 1 |\n"
    assert table_lines(["a", "b"], []) == ["| a | b |", "|---|---|"]


def test_a_pipe_or_line_break_in_a_cell_does_not_split_it_and_reads_back():
    text = markdown_table(["k", "v"], [("a|b", "two\nlines")])
    assert text.splitlines()[2] == "| a\\|b | two lines |"
    assert markdown_rows(text) == [["a|b", "two lines"]]


def test_cell_formatter_and_alignment():
    lines = table_lines(["n", "x", "y", "z"], [(1, 2, 3, 4)], cell=lambda v: f"{v:03d}",
                        align=[None, "left", "right", "center"])
    assert lines[1:] == ["|---|:---|---:|:---:|", "| 001 | 002 | 003 | 004 |"]
    assert markdown_rows("\n".join(lines)) == [["001", "002", "003", "004"]]
    with pytest.raises(ValueError, match="2 alignments for 4 columns"):
        table_lines(["n", "x", "y", "z"], [], align=["left", "right"])
