"""The README and docs stand on their own: every relative link, anchor and repository path
they cite exists, and none cites the team's notes outside the repository."""

from __future__ import annotations

import ast
import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PAGES = [ROOT / "README.md", *sorted((ROOT / "docs").rglob("*.md"))]
FENCED_BLOCK = re.compile(r"^```.*?^```", re.M | re.S)
LINK = re.compile(r"!?\[[^\]]*\]\(([^)\s]+)(?:\s+\"[^\"]*\")?\)")
SCHEME = re.compile(r"[A-Za-z][A-Za-z0-9+.-]*:")
FILE_TREE_DRAWING = re.compile(r"[├└│]")


def page_id(page: Path) -> str:
    return str(page.relative_to(ROOT))


def slug(heading: str) -> str:
    """GitHub's anchor of a heading: lower case, punctuation dropped, spaces to hyphens."""
    return re.sub(r"[^\w\- ]", "", heading.strip().lower()).replace(" ", "-")


def anchors(page: Path) -> set[str]:
    """The anchors of the headings of ``page``, outside code blocks."""
    prose = FENCED_BLOCK.sub("", page.read_text(encoding="utf-8"))
    return {slug(heading) for heading in re.findall(r"^#{1,6}\s+(.*)$", prose, re.M)}


def resolves(page: Path, target: str) -> bool:
    """Whether the relative link ``target`` of ``page`` names a file (and heading) that exists."""
    path, _, anchor = target.partition("#")
    linked = (page.parent / path).resolve() if path else page
    if not linked.exists():
        return False
    return not anchor or (linked.suffix == ".md" and anchor in anchors(linked))


def missing_link_targets(page: Path) -> list[str]:
    """The relative links of ``page`` (outside code blocks) that do not resolve."""
    prose = FENCED_BLOCK.sub("", page.read_text(encoding="utf-8"))
    relative = [target for target in LINK.findall(prose) if not SCHEME.match(target)]
    return [target for target in relative if not resolves(page, target)]


def repository_folders(root: Path) -> list[str]:
    """The top-level folders of ``root`` that belong to the repository: not ``.git`` and
    none that its ``.gitignore`` names (a virtual environment, caches, ``results/``)."""
    gitignore = root / ".gitignore"
    lines = gitignore.read_text(encoding="utf-8").splitlines() if gitignore.exists() else []
    ignored = {line.strip().rstrip("/") for line in lines} | {".git"}
    return sorted(p.name for p in root.iterdir() if p.is_dir() and p.name not in ignored)


def repository_path_pattern(root: Path) -> re.Pattern[str]:
    """Paths into one of the repository's top-level folders, relative to ``root``, with an
    optional ``::test_name`` (a pytest node id)."""
    folders = "|".join(re.escape(name) for name in repository_folders(root))
    return re.compile(rf"(?<![\w./-])(?:\./)?((?:{folders})/[\w./-]*)(?:::(\w+))?")


def defined_names(source: Path) -> set[str]:
    """The functions and classes defined in the Python file ``source``, at any depth."""
    tree = ast.parse(source.read_text(encoding="utf-8"))
    return {
        node.name
        for node in ast.walk(tree)
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef)
    }


def build_outputs(root: Path) -> list[str]:
    """The folders inside the repository's folders that its ``.gitignore`` names
    (``docs/_build``): a command may write there, and a clone does not have them."""
    gitignore = root / ".gitignore"
    lines = gitignore.read_text(encoding="utf-8").splitlines() if gitignore.exists() else []
    return [line.strip().rstrip("/") for line in lines if "/" in line.strip().rstrip("/")]


def missing_repository_paths(page: Path, root: Path = ROOT) -> list[str]:
    """Paths into ``root`` cited anywhere on ``page`` (prose, code spans, commands) that do
    not exist; a file tree's lines are relative to its own root and are left out, and so
    are the build outputs ``.gitignore`` names."""
    pattern = repository_path_pattern(root)
    outputs = build_outputs(root)
    missing = []
    for line in page.read_text(encoding="utf-8").splitlines():
        if FILE_TREE_DRAWING.search(line):
            continue
        for cited, name in pattern.findall(line):
            if any(cited == output or cited.startswith(f"{output}/") for output in outputs):
                continue
            path = root / cited.rstrip(".,")
            if not path.exists() or (name and name not in defined_names(path)):
                missing.append(f"{cited}::{name}" if name else cited)
    return missing


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_every_relative_link_exists(page):
    assert missing_link_targets(page) == [], f"{page_id(page)} links to what does not exist"


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_every_repository_path_cited_exists(page):
    assert missing_repository_paths(page) == [], f"{page_id(page)} cites what does not exist"


@pytest.mark.parametrize("page", PAGES, ids=page_id)
def test_no_page_cites_notes_outside_the_repository(page):
    text = page.read_text(encoding="utf-8")
    assert not re.findall(r"DESIGN\.md|shared/", text), f"{page_id(page)} cites notes outside the repository"


def test_the_checks_catch_a_broken_link_anchor_path_and_test_name(tmp_path):
    """The checkers name every broken citation of a page, and only those."""
    page = tmp_path / "docs" / "page.md"
    page.parent.mkdir()
    (tmp_path / "tests").mkdir()
    (tmp_path / "tests" / "test_real.py").write_text("def test_there():\n    pass\n", encoding="utf-8")
    (tmp_path / ".venv").mkdir()
    (tmp_path / ".gitignore").write_text(".venv/\ndocs/_build/\n", encoding="utf-8")
    page.write_text(
        "# A page\n\n[gone](gone.md), [bad anchor](#no-such-heading), [fine](#a-page),\n"
        "[web](https://example.org), `tests/test_real.py::test_there`,\n"
        "`tests/test_real.py::test_missing` and `tests/test_gone.py`; `.venv/bin/pip` is not ours,\n"
        "`docs/_build/html/index.html` is built, `docs/_built/gone.html` is not.\n\n"
        "```\n└── tests/only_in_a_tree.py\n```\n",
        encoding="utf-8",
    )
    assert missing_link_targets(page) == ["gone.md", "#no-such-heading"]
    expected = ["tests/test_real.py::test_missing", "tests/test_gone.py", "docs/_built/gone.html"]
    assert missing_repository_paths(page, tmp_path) == expected
