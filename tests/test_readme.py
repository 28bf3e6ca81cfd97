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
