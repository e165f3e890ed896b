"""Issue 14: every doc a file points at exists (help texts, docstrings, comments, docs/, README)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
MD_NAME = re.compile(r"(?<![\w/.-])((?:\.\./)*[\w.-]+(?:/[\w.-]+)*\.md)\b")
MD_LINK = re.compile(r"\]\(([^)#\s]+)(?:#[^)]*)?\)")
# names that are files a program writes into a folder, not documents of this repository
WRITTEN_NAMES = {"README.md", "summary.md"}


def _sources() -> list[Path]:
    files = sorted((ROOT / "src").rglob("*.py")) + sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"]
    return [f for f in files if "__pycache__" not in f.parts]


def _resolves(ref: str, where: Path) -> bool:
    candidates = [ROOT / ref, where.parent / ref, ROOT / "docs" / ref]
    return any(c.exists() for c in candidates)


def test_every_md_name_exists():
    bad = []
    for f in _sources():
        for n, line in enumerate(f.read_text(encoding="utf-8").splitlines(), start=1):
            for ref in MD_NAME.findall(line):
                if Path(ref).name in WRITTEN_NAMES and "/" not in ref:
                    continue
                if not _resolves(ref, f):
                    bad.append(f"{f.relative_to(ROOT)}:{n}: {ref}")
    assert not bad, "links to documents that do not exist:\n" + "\n".join(bad)


@pytest.mark.parametrize("doc", sorted((ROOT / "docs").glob("*.md")) + [ROOT / "README.md"], ids=lambda p: p.name)
def test_markdown_links_resolve(doc):
    bad = []
    for target in MD_LINK.findall(doc.read_text(encoding="utf-8")):
        if re.match(r"^[a-z]+://", target) or target.startswith("mailto:"):
            continue
        if not (doc.parent / target).exists():
            bad.append(target)
    assert not bad, f"{doc.name}: broken links {bad}"


def test_the_old_upper_case_names_are_gone():
    old = [f"{f.relative_to(ROOT)}" for f in _sources() if re.search(r"\b(DRIVE_FORMAT|ALGORITHM)\.md", f.read_text(encoding="utf-8"))]
    assert not old, f"still pointing at DRIVE_FORMAT.md / ALGORITHM.md: {old}"
