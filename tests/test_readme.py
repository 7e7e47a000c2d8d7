"""The README a newcomer reads: short, its links and pictures present, the nomenclature figure drawn
by its script (the commands themselves are run by the documentation's own test)."""
from __future__ import annotations

import re
import runpy
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def _links(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    return [t for t in re.findall(r"\]\(([^)#\s]+)", text) if not re.match(r"[a-z]+://", t)]


def test_the_readme_is_short_and_says_the_essentials():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    assert len(text.splitlines()) <= 200
    for heading in ("## Two commands", "## Quick start", "## The lab's path", "## The pipeline, folder by folder",
                    "## Documentation"):
        assert heading in text, heading
    assert "make demo" in text and "make test" in text
    for manager in ("brew install ngspice", "conda install -c conda-forge ngspice", "dnf install ngspice"):
        assert manager in text, manager


def test_every_link_and_picture_of_the_readme_and_docs_exists():
    pages = [ROOT / "README.md", ROOT / "benchmarks" / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    missing = []
    for page in pages:
        for target in _links(page):
            if not (page.parent / target).exists():
                missing.append(f"{page.relative_to(ROOT)} -> {target}")
    assert missing == []


def test_the_nomenclature_figure_is_drawn_by_its_script(tmp_path):
    draw = runpy.run_path(str(ROOT / "docs" / "nomenclature.py"))["draw"]
    out = draw(tmp_path / "n.png")
    assert out.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and out.stat().st_size > 10_000
    assert (ROOT / "docs" / "nomenclature.png").is_file()
    text = (ROOT / "docs" / "nomenclature.md").read_text(encoding="utf-8")
    # the signs, as the thesis defines them (Figure 2-2, Sections 2.2-2.5)
    assert "β = θ − α" in text and "positive clockwise" in text and "positive in the +α direction" in text
