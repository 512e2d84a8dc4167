"""The README is a front page, and every relative link of it and of docs/ resolves.

A link is ``[text](target)`` or ``![alt](target)`` outside code; a relative
target must name an existing file or folder (relative to the page), and its
``#anchor``, if any, a heading of that Markdown file under GitHub's rule: the
heading's text in lower case, punctuation dropped (letters, digits, ``_``,
``-`` and spaces kept), each space a ``-``, and ``-1``, ``-2``, ... appended to
repeats.
"""
from __future__ import annotations

import re
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]

FENCE = re.compile(r"^(```|~~~).*?^\1[^\n]*$", re.M | re.S)
CODE_SPAN = re.compile(r"(`+)(?:.+?)\1", re.S)
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\[\]]*\])*\]\(\s*<?([^)\s>]+)>?(?:\s+\"[^\"]*\")?\s*\)")
HEADING = re.compile(r"^(#{1,6})\s+(.*?)\s*#*\s*$", re.M)


def prose(markdown: str) -> str:
    """The text outside fenced code blocks."""
    return FENCE.sub("", markdown)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading's Markdown text."""
    text = re.sub(r"!?\[([^\]]*)\]\([^)]*\)", r"\1", heading)  # a link: its text
    text = text.strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(path: Path) -> set[str]:
    seen: dict[str, int] = {}
    out = set()
    for _, title in HEADING.findall(prose(path.read_text(encoding="utf-8"))):
        base = slug(title)
        n = seen.get(base, 0)
        seen[base] = n + 1
        out.add(base if n == 0 else f"{base}-{n}")
    return out


def broken_links(page: Path) -> list[str]:
    """Every relative link of ``page`` that does not resolve, with the reason."""
    text = CODE_SPAN.sub(lambda m: "", prose(page.read_text(encoding="utf-8")))
    bad = []
    for target in LINK.findall(text):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target, re.I):  # http:, https:, mailto:
            continue
        file, _, anchor = target.partition("#")
        dest = (page.parent / file).resolve() if file else page
        if not dest.exists():
            bad.append(f"{page.relative_to(ROOT)}: {target}: no such file")
        elif anchor and (dest.suffix != ".md" or anchor not in anchors(dest)):
            bad.append(f"{page.relative_to(ROOT)}: {target}: no heading #{anchor} in {dest.name}")
    return bad


@pytest.mark.parametrize("heading, anchor", [
    ("Adaptive thrust (not from the paper)", "adaptive-thrust-not-from-the-paper"),
    ("What `compare` writes (`--out DIR`, default `results/compare-<timestamp>`)",
     "what-compare-writes---out-dir-default-resultscompare-timestamp"),
    ("`[scenarios]` (every scenario)", "scenarios-every-scenario"),
    ("Tables 4 and 5", "tables-4-and-5"),
    ("Reference derivatives (inputs of eq. 11, 12)", "reference-derivatives-inputs-of-eq-11-12"),
    ("The [FMU](fmu.md) in another tool", "the-fmu-in-another-tool"),
])
def test_slug_follows_githubs_rule(heading, anchor):
    assert slug(heading) == anchor


def test_a_missing_file_or_heading_is_found(tmp_path, monkeypatch):
    monkeypatch.setattr(sys.modules[__name__], "ROOT", tmp_path)
    (tmp_path / "a.md").write_text("# Title\n\n## Twice\n\n## Twice\n\n```\n## Not a heading\n```\n"
                                   "[ok](#twice-1) [ok](b.md) ![ok](a.md#title) [web](https://x.y/z)\n"
                                   "`[code](nowhere.md)` [bad](#twice-2) [bad](c.md) [bad](b.md#x)\n"
                                   "[bad](#not-a-heading)\n", encoding="utf-8")
    (tmp_path / "b.md").write_text("text\n", encoding="utf-8")
    assert broken_links(tmp_path / "a.md") == [
        "a.md: #twice-2: no heading #twice-2 in a.md", "a.md: c.md: no such file",
        "a.md: b.md#x: no heading #x in b.md", "a.md: #not-a-heading: no heading #not-a-heading in a.md"]


@pytest.mark.parametrize("page", PAGES, ids=[str(p.relative_to(ROOT)) for p in PAGES])
def test_every_relative_link_resolves(page):
    assert broken_links(page) == []


def test_the_readme_is_a_front_page_under_300_lines():
    lines = (ROOT / "README.md").read_text(encoding="utf-8").splitlines()
    assert len(lines) < 300, len(lines)
