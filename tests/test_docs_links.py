"""Every relative link in the README and the docs leads somewhere: the file exists, and a
``#fragment`` names one of its headings (GitHub's heading ids: lower case, punctuation dropped,
spaces as hyphens, ``-1``, ``-2`` … for repeats)."""

from __future__ import annotations

import re
from functools import cache
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").rglob("*.md"))]
LINK = re.compile(r"\[[^\]]*\]\(([^)\s]+)\)")


@cache
def heading_ids(path: Path) -> set[str]:
    """The ids GitHub gives ``path``'s Markdown headings (outside code blocks), read once per
    page however many links name it."""
    ids: set[str] = set()
    seen: dict[str, int] = {}
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)
    for title in re.findall(r"^#{1,6} +(.+?) *$", text, flags=re.M):
        slug = re.sub(r"[^\w\- ]", "", title.strip().lower()).replace(" ", "-")
        count = seen.get(slug, 0)
        seen[slug] = count + 1
        ids.add(slug if count == 0 else f"{slug}-{count}")
    return ids


def relative_links(path: Path) -> list[str]:
    """The link targets of ``path`` that are not web addresses (outside code blocks)."""
    text = re.sub(r"```.*?```", "", path.read_text(), flags=re.S)
    return [t for t in LINK.findall(text) if not re.match(r"[a-z]+:", t)]


LINKS = sorted({(p.relative_to(REPO).as_posix(), t) for p in DOCS for t in relative_links(p)})


def test_heading_ids_follow_github() -> None:
    page = REPO / "docs" / "experiments" / "apolloscape.md"
    ids = heading_ids(page)
    assert "after-the-shipped-budget-apolloscapeyamls-30-epochs" in ids
    assert "tried-the-ground-truth-modes-mse-beside-its-nll-modelmse_weight-not-adopted" in ids


@pytest.mark.parametrize(("doc", "target"), LINKS)
def test_link_resolves(doc: str, target: str) -> None:
    file, _, fragment = target.partition("#")
    page = (REPO / doc).parent / file if file else REPO / doc
    assert page.exists(), f"{doc}: the link {target!r} leads to no file {page}"
    if fragment and page.suffix == ".md":
        assert fragment in heading_ids(page), (
            f"{doc}: the link {target!r} names no heading of {page.relative_to(REPO)}"
        )
