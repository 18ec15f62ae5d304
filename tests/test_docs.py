"""The README and the docs pages a newcomer reads: short, and pointing only at what exists.

(`make docs` builds the site with `mkdocs build --strict`, which .ci/run runs: a broken link or a
missing page inside docs/ fails there.)"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
#: Generated blocks (owned by their generators, not checked here): `<!-- NAME: begin -->`.
GENERATED = re.compile(r"<!-- ([\w-]+): begin -->.*?<!-- \1: end -->", re.S)
MAX_WORDS = 80


def prose_blocks(text: str) -> list[str]:
    """The paragraphs, bullets and table rows of Markdown ``text``, outside code and
    generated blocks."""
    text = GENERATED.sub("", re.sub(r"^```.*?^```", "", text, flags=re.S | re.M))
    blocks: list[str] = []
    for para in re.split(r"\n\s*\n", text):
        lines = para.splitlines()
        if any(line.lstrip().startswith(("- ", "* ", "|")) for line in lines):
            current: list[str] = []  # one bullet (with its continuation lines) or table row
            for line in lines:
                if line.lstrip().startswith(("- ", "* ", "|")) and current:
                    blocks.append(" ".join(current))
                    current = []
                current.append(line.strip())
            blocks.append(" ".join(current))
        elif para.strip():
            blocks.append(" ".join(line.strip() for line in lines))
    return blocks


def test_readme_is_short():
    lines = README.read_text().splitlines()
    assert len(lines) <= 150, f"README.md has {len(lines)} lines"


def test_no_readme_paragraph_or_bullet_over_80_words():
    long = [b[:80] for b in prose_blocks(README.read_text()) if len(b.split()) > MAX_WORDS]
    assert not long, long


def test_readme_keeps_its_generated_blocks():
    assert "<!-- glance: begin -->" in README.read_text()


#: Files outside the docs site (mkdocs build --strict checks the links of docs/ pages).
OUTSIDE_THE_SITE = ["README.md", "CONTRIBUTING.md"]


@pytest.mark.parametrize("path", OUTSIDE_THE_SITE)
def test_links_resolve_inside_the_repository(path):
    """A relative link resolves to a file of the checkout; none leaves it."""
    text = GENERATED.sub("", (ROOT / path).read_text())  # generated blocks: their generators'
    for target in re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text):
        if re.match(r"[a-z]+:", target):
            continue  # a URL
        resolved = ((ROOT / path).parent / target).resolve()
        assert resolved.is_relative_to(ROOT), f"{path}: {target} leaves the repository"
        assert resolved.exists(), f"{path}: {target} is missing"


@pytest.mark.parametrize("path", [*OUTSIDE_THE_SITE, *sorted(
    str(p.relative_to(ROOT)) for p in (ROOT / "docs").rglob("*.md"))])
def test_the_scripts_and_experiments_a_page_names_exist(path):
    """A page that says `scripts/x.py` or `experiments/x.yaml` names a file of the checkout."""
    text = GENERATED.sub("", (ROOT / path).read_text())
    named = set(re.findall(r"(?:scripts|experiments)/[a-z0-9_][\w-]*\.(?:py|sh|yaml)", text))
    assert not [n for n in named if not (ROOT / n).exists()], (path, named)


def test_no_project_file_points_outside_the_repository():
    """No tracked text file refers to a folder beside the checkout (``../shared``) or to the
    machine's own folders."""
    import subprocess

    listed = subprocess.run(["git", "ls-files"], cwd=ROOT, capture_output=True, text=True)
    if listed.returncode != 0:
        pytest.skip("not a git checkout")
    found = []
    for name in listed.stdout.splitlines():
        path = ROOT / name
        if path.suffix not in (".md", ".py", ".yml", ".yaml", ".toml", ".sh", ".cfg", ".txt") \
                and path.name not in ("Makefile", "run"):
            continue
        if name == "tests/test_docs.py" or not path.is_file():
            continue
        text = path.read_text(errors="replace")
        if "../shared" in text or "/work/" in text:
            found.append(name)
    assert not found, found
