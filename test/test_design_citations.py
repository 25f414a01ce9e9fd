"""Every citation of the design document points at a section of docs/DESIGN.md that exists.

Code and docs cite the design as ``docs/DESIGN.md §N`` (or ``... section N``); the document is in
the repository, so a person who clones armlab can follow every citation. Nothing may cite a file
outside the repository.
"""

from __future__ import annotations

import re
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DESIGN = ROOT / "docs" / "DESIGN.md"
CITATION = re.compile(r"DESIGN\.md(?:'s)?\s*(?:§|section\s+)(\d+)(?:\s+item\s+(\d+))?")
ANY_MENTION = re.compile(r"(?<![\w/.])((?:[\w./-]*/)?DESIGN\.md)")
TEXT_SUFFIXES = {".py", ".md", ".yaml", ".yml", ".sh", ".toml", ".cfg", ".xml", ".txt", ".ini", ""}


def tracked_files() -> list[Path]:
    out = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True, check=False)
    if out.returncode != 0:  # not a git checkout (e.g. an exported tree): walk it
        return [p for p in ROOT.rglob("*") if p.is_file() and ".venv" not in p.parts
                and not {"build", "install", "log", "runs", ".git"} & set(p.relative_to(ROOT).parts)]
    return [ROOT / line for line in out.stdout.splitlines() if line]


def texts() -> list[tuple[Path, str]]:
    result = []
    for p in tracked_files():
        if p.suffix not in TEXT_SUFFIXES or not p.is_file() or p.stat().st_size > 2_000_000:
            continue
        try:
            result.append((p, p.read_text(encoding="utf-8")))
        except UnicodeDecodeError:
            continue
    return result


def sections() -> dict[int, str]:
    heads = re.findall(r"^## (\d+)\. (.+)$", DESIGN.read_text(encoding="utf-8"), flags=re.M)
    return {int(n): body for n, body in heads}


def items(section: int) -> set[int]:
    text = DESIGN.read_text(encoding="utf-8")
    m = re.search(rf"^## {section}\. .*?(?=^## |\Z)", text, flags=re.M | re.S)
    return {int(n) for n in re.findall(r"^(\d+)\. ", m.group(0) if m else "", flags=re.M)}


def test_design_document_exists_with_numbered_sections() -> None:
    assert DESIGN.is_file()
    assert sorted(sections()) == list(range(1, len(sections()) + 1)) and len(sections()) >= 6


def test_every_section_citation_exists() -> None:
    known = sections()
    bad = []
    count = 0
    for path, text in texts():
        for m in CITATION.finditer(text):
            count += 1
            sec = int(m.group(1))
            line = text.count("\n", 0, m.start()) + 1
            if sec not in known:
                bad.append(f"{path.relative_to(ROOT)}:{line}: §{sec} (sections: {sorted(known)})")
            elif m.group(2) and int(m.group(2)) not in items(sec):
                bad.append(f"{path.relative_to(ROOT)}:{line}: §{sec} item {m.group(2)} does not exist")
    assert count > 20, "the scan found almost no citations: the pattern is broken"
    assert not bad, "citations of sections that do not exist:\n" + "\n".join(bad)


def test_design_is_cited_by_its_repository_path() -> None:
    """``DESIGN.md`` always means docs/DESIGN.md: cited as that path, or linked relatively from docs/."""
    bad = []
    for path, text in texts():
        rel = path.relative_to(ROOT)
        for m in ANY_MENTION.finditer(text):
            name = m.group(1)
            ok = name == "docs/DESIGN.md" or (rel.parts[0] == "docs" and name == "DESIGN.md"
                                              and text[m.start() - 1:m.start()] == "(")
            if rel == Path("docs/DESIGN.md") or rel == Path("test/test_design_citations.py"):
                continue
            if not ok:
                line = text.count("\n", 0, m.start()) + 1
                bad.append(f"{rel}:{line}: {text[max(0, m.start() - 20):m.end() + 12]!r}")
    assert not bad, "cite the design document as docs/DESIGN.md:\n" + "\n".join(bad[:40])


@pytest.mark.parametrize("needle", ["../shared", "shared/DESIGN", "shared/paper"])
def test_nothing_cites_files_outside_the_repository(needle: str) -> None:
    hits = [str(p.relative_to(ROOT)) for p, t in texts() if needle in t
            and p.relative_to(ROOT) != Path("test/test_design_citations.py")]
    assert not hits, f"{needle!r} cited in {hits}"
