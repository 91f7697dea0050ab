"""The README and docs/: a short README whose first lines are the two commands, and
relative links and pictures that all resolve (files, and headings within pages)."""
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
COMMANDS = """# EBD editor

```bash
bash scripts/run-editor.sh   # fresh machine: set up, then start the editor on a bundled sample
bash scripts/test.sh         # fresh machine: set up, then run the whole test suite
```
"""
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)\)")


def prose(text: str) -> str:
    """``text`` without fenced code blocks and inline code, where brackets are not links."""
    text = re.sub(r"^```.*?^```", "", text, flags=re.S | re.M)
    return re.sub(r"`[^`]*`", "", text)


def headings(page: Path) -> set[str]:
    """The anchors GitHub gives the headings of ``page`` (a heading's inline code keeps its
    text, without the backticks)."""
    text = re.sub(r"^```.*?^```", "", page.read_text(encoding="utf-8"), flags=re.S | re.M)
    slugs: dict[str, int] = {}
    found = set()
    for line in text.splitlines():
        if line.startswith("#"):
            slug = re.sub(r"[^\w\- ]", "", line.lstrip("#").strip().lower()).replace(" ", "-")
            found.add(slug if slug not in slugs else f"{slug}-{slugs[slug]}")
            slugs[slug] = slugs.get(slug, 0) + 1
    return found


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.relative_to(ROOT).as_posix())
def test_every_relative_link_and_picture_resolves(page):
    broken = []
    for target in LINK.findall(prose(page.read_text(encoding="utf-8"))):
        if re.match(r"[a-z][a-z0-9+.-]*:", target):  # https:, mailto: (never fetched)
            continue
        path, _, anchor = target.partition("#")
        file = (page.parent / path).resolve() if path else page
        if not file.is_file():
            broken.append(target)
        elif anchor and file.suffix == ".md" and anchor not in headings(file):
            broken.append(target)
    assert not broken, f"{page.name}: {broken}"


def test_the_readme_is_short_and_starts_with_the_two_commands():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert text.startswith(COMMANDS)
    assert (ROOT / "scripts" / "run-editor.sh").is_file()
    assert (ROOT / "scripts" / "test.sh").is_file()
    assert len(text.splitlines()) <= 250


@pytest.mark.parametrize("page", PAGES[1:], ids=lambda p: p.relative_to(ROOT).as_posix())
def test_each_doc_opens_with_a_title_and_what_it_covers(page):
    lines = [line for line in page.read_text(encoding="utf-8").splitlines() if line.strip()]
    assert lines[0].startswith("# ") and not lines[1].startswith("#")
