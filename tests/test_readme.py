"""The README stays a user's page: at most 15,000 characters, and every docs/ page it links exists
(the history of numerics, verification and performance lives in docs/ and commit messages)."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = (ROOT / "README.md").read_text(encoding="utf-8")
LINK = re.compile(r"\]\((docs/[^)#\s]+)(?:#[^)\s]*)?\)")


def test_readme_is_at_most_15000_characters():
    assert len(README.encode("utf-8")) <= 15_000, len(README.encode("utf-8"))  # bytes, as the landing check counts


def test_readme_links_the_docs():
    assert len(LINK.findall(README)) >= 3


@pytest.mark.parametrize("target", sorted(set(LINK.findall(README))))
def test_every_docs_link_in_the_readme_exists(target):
    assert (ROOT / target).is_file(), target


@pytest.mark.parametrize("page", sorted((ROOT / "docs").glob("*.md")), ids=lambda p: p.name)
def test_every_relative_link_in_docs_exists(page):
    for target in re.findall(r"\]\(([^)#\s:]+)(?:#[^)\s]*)?\)", page.read_text(encoding="utf-8")):
        assert (page.parent / target).is_file(), f"{page.name} links {target}"


PYTHON_BLOCKS = re.findall(r"```python\n(.*?)```", README, flags=re.S)


def test_the_readme_has_python_snippets():
    assert len(PYTHON_BLOCKS) >= 2


@pytest.mark.parametrize("block", PYTHON_BLOCKS, ids=lambda b: b.splitlines()[0][:40])
def test_each_python_snippet_runs_as_pasted(block, tmp_path, monkeypatch):
    """Each block alone, in a fresh namespace and an empty folder: its own imports, nothing else."""
    monkeypatch.chdir(tmp_path)
    exec(compile(block, "README.md", "exec"), {"__name__": "__readme__"})
