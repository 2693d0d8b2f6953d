"""Every document link resolves inside the repository.

- Every relative link and image of README.md and docs/*.md names a file of the repository, and
  every anchor (``PAGE#anchor``, ``#anchor``) a heading of that page, by GitHub's rule
  (lower case, punctuation dropped, spaces to hyphens, ``-1``, ``-2`` for repeats).
- Every ``*.md`` that a file of src/, config/, scripts/ or tests/ names exists (repository
  root or docs/; the report.md, summary.md and frontier.md a run writes are outputs), and a
  cited section of docs/model.md ("docs/model.md section 5", "docs/model.md 2",
  'docs/model.md "Time and the control loop"') is a heading of that page.
- Nothing cites a document outside the repository (the design and reference notes the project
  was started from are not part of it; docs/model.md holds what the code relies on).
"""

from __future__ import annotations

import re
from collections import Counter
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
PAGES = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
CODE_DIRS = ("src", "config", "scripts", "tests")
FENCE = re.compile(r"^(```|~~~).*?^\1", re.S | re.M)
INLINE_CODE = re.compile(r"`[^`\n]*`")
LINK = re.compile(r"!?\[(?:[^\[\]]|\[[^\]]*\])*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
HEADING = re.compile(r"^#{1,6}\s+(.*?)\s*#*\s*$", re.M)


def slug(heading: str) -> str:
    """GitHub's anchor of a heading's text."""
    text = re.sub(r"`([^`]*)`", r"\1", heading).strip().lower()
    text = re.sub(r"[^\w\- ]", "", text)
    return text.replace(" ", "-")


def anchors(page: Path) -> set[str]:
    text = FENCE.sub("", page.read_text())
    seen: Counter[str] = Counter()
    out = set()
    for heading in HEADING.findall(text):
        base = slug(heading)
        out.add(base if seen[base] == 0 else f"{base}-{seen[base]}")
        seen[base] += 1
    return out


def links(page: Path) -> list[str]:
    text = INLINE_CODE.sub("", FENCE.sub("", page.read_text()))
    return LINK.findall(text)


def test_the_pages_are_found() -> None:
    assert (REPO / "docs" / "model.md") in PAGES and len(PAGES) >= 5


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(REPO).as_posix())
def test_every_relative_link_and_anchor_resolves(page: Path) -> None:
    broken = []
    for target in links(page):
        if re.match(r"^[a-z][a-z0-9+.-]*:", target):  # http:, https:, mailto:
            continue
        path_part, _, anchor = target.partition("#")
        dest = (page.parent / path_part).resolve() if path_part else page
        if not dest.exists():
            broken.append(f"{target}: no file {dest}")
            continue
        if REPO not in dest.parents and dest != REPO:
            broken.append(f"{target}: outside the repository")
            continue
        if anchor and dest.suffix == ".md" and anchor not in anchors(dest):
            broken.append(f"{target}: no heading #{anchor} in {dest.relative_to(REPO)}")
    assert not broken, f"{page.relative_to(REPO)}:\n" + "\n".join(broken)


def _code_files() -> list[Path]:
    files = []
    for top in CODE_DIRS:
        for path in (REPO / top).rglob("*"):
            if path.is_file() and "__pycache__" not in path.parts and path.suffix != ".pyc":
                files.append(path)
    return files


# Markdown files the code writes into a run's output directory: names of outputs, not citations.
WRITTEN = {"report.md", "summary.md", "frontier.md"}
MD_NAME = re.compile(r"(?<![\w/.-])((?:[\w.-]+/)*[\w-]+\.md)\b")
MODEL_CITATION = re.compile(
    r"docs/model\.md(?:,)?\s+(?:section\s+)?(\d+)\b|docs/model\.md,? \"([^\"]+)\""
)


def test_every_md_named_in_the_code_exists() -> None:
    missing = []
    for path in _code_files():
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        for name in set(MD_NAME.findall(text)):
            if name.startswith(("http", "www.")) or Path(name).name in WRITTEN:
                continue
            candidates = [REPO / name, REPO / "docs" / name, REPO / "docs" / Path(name).name]
            if not any(c.is_file() for c in candidates):
                missing.append(f"{path.relative_to(REPO)}: {name}")
    assert not missing, "\n".join(sorted(missing))


def test_cited_sections_of_the_model_page_exist() -> None:
    headings = HEADING.findall(FENCE.sub("", (REPO / "docs" / "model.md").read_text()))
    numbers = {m.group(1) for h in headings if (m := re.match(r"(\d+)\.", h))}
    wrong = []
    for path in [*_code_files(), *PAGES]:
        if path == Path(__file__).resolve():
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        for number, title in MODEL_CITATION.findall(text.replace("\n", " ")):
            if number and number not in numbers:
                wrong.append(f"{path.relative_to(REPO)}: docs/model.md section {number}")
            if title and not any(title.lower() in h.lower() for h in headings):
                wrong.append(f'{path.relative_to(REPO)}: docs/model.md "{title}"')
    assert not wrong, "\n".join(wrong)


OUTSIDE = re.compile(r"\.\./shared|/work/shared|\bDESIGN\.md|\bREFERENCE\.md")


def test_nothing_cites_a_document_outside_the_repository() -> None:
    found = []
    for path in [*_code_files(), *PAGES]:
        if path == Path(__file__).resolve():
            continue
        try:
            text = path.read_text()
        except UnicodeDecodeError:
            continue
        for number, line in enumerate(text.splitlines(), 1):
            if OUTSIDE.search(line):
                found.append(f"{path.relative_to(REPO)}:{number}: {line.strip()[:90]}")
    assert not found, "\n".join(found)


def test_the_readme_is_a_tour_of_at_most_250_lines() -> None:
    lines = (REPO / "README.md").read_text().splitlines()
    assert len(lines) <= 250, f"README.md has {len(lines)} lines: move the detail into docs/"
    headings = [h for h in HEADING.findall(FENCE.sub("", "\n".join(lines)))]
    # the two commands come first, before any results
    assert headings.index("Two commands") < headings.index("Results")
