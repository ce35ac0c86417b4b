"""The docs: their Python blocks run, their links hold, the code cites only files that exist."""

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
DOCS = sorted((ROOT / "docs").glob("*.md"))
PAGES = [ROOT / "README.md", ROOT / "CONTRIBUTING.md", *DOCS]


def python_blocks(path: Path) -> list[str]:
    return re.findall(r"```python\n(.*?)```", path.read_text(), re.S)


@pytest.mark.parametrize("page", [p for p in DOCS if python_blocks(p)], ids=lambda p: p.name)
def test_each_docs_page_runs_on_its_own(page, monkeypatch):
    monkeypatch.chdir(ROOT)  # paths in the blocks are relative to the repository
    namespace: dict = {}  # one page, one namespace: a page needs no other page
    for block in python_blocks(page):
        exec(compile(block, str(page), "exec"), namespace)


def _anchors(path: Path) -> set[str]:
    """GitHub's anchors of a Markdown file's headings."""
    out = set()
    for heading in re.findall(r"^#+ (.+)$", path.read_text(), re.M):
        slug = re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")
        out.add(slug)
    return out


@pytest.mark.parametrize("page", PAGES, ids=lambda p: p.name)
def test_links_hold(page):
    text = re.sub(r"```.*?```", "", page.read_text(), flags=re.S)  # links outside code
    for target in re.findall(r"\]\(([^)\s]+)\)", text):
        if target.startswith(("http://", "https://", "mailto:")):
            continue
        file, _, anchor = target.partition("#")
        path = (page.parent / file).resolve() if file else page
        assert path.exists(), f"{page.name}: link to missing {target}"
        if anchor:
            assert anchor in _anchors(path), f"{page.name}: no heading for #{anchor} in {file}"


CITED = re.compile(
    r"(?<![\w./])((?:docs|models|tests|scripts|examples|src)/[\w./-]*\w\."
    r"(?:md|toml|urdf|xml|csv|npz|py|png|yaml|json))\b"
)


def test_code_cites_only_files_in_the_repository():
    missing, outside = [], []
    for folder in ("src", "scripts", "tests", "examples"):
        for source in (ROOT / folder).rglob("*.py"):
            text = source.read_text()
            for cited in CITED.findall(text):
                if not (ROOT / cited).exists() and not (ROOT / "src" / "rapm_pin" / cited).exists():
                    missing.append(f"{source.relative_to(ROOT)}: {cited}")
            if re.search(r"shared/(reference|paper|peer_models)|\.\./paper", text):
                outside.append(str(source.relative_to(ROOT)))
    assert outside == []
    assert missing == []
