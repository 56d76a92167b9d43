"""The documentation site's sources: an API page for every public module, the re-exported
names listed, and the README's build command the one CI runs. (CI builds the site itself
with warnings as errors; this checks what a build would silently leave out.)"""

from __future__ import annotations

import importlib
import re
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
API = ROOT / "docs" / "api"
PACKAGE = ROOT / "toolkit" / "activeslam"


def public_modules() -> list[str]:
    """``activeslam``, ``activeslam.testing`` and their modules not named with an underscore."""
    names = []
    for path in sorted(PACKAGE.rglob("*.py")):
        parts = path.relative_to(PACKAGE.parent).with_suffix("").parts
        if parts[-1] == "__init__":
            parts = parts[:-1]
        if not any(part.startswith("_") for part in parts):
            names.append(".".join(parts))
    return names


def test_public_modules_are_found():
    modules = public_modules()
    assert {"activeslam", "activeslam.plot", "activeslam.testing", "activeslam.testing.strategies"} <= set(
        modules
    )
    assert not [name for name in modules if "._" in name]


@pytest.mark.parametrize("module", public_modules())
def test_every_public_module_has_an_api_page_in_the_toctree(module):
    page = API / f"{module}.md"
    assert page.is_file(), f"docs/api/{module}.md is missing"
    assert f".. automodule:: {module}\n" in page.read_text(encoding="utf-8")
    toctree = (API / "index.md").read_text(encoding="utf-8")
    assert re.search(rf"^{re.escape(module)}$", toctree, re.M), f"docs/api/index.md does not list {module}"


@pytest.mark.parametrize("package", ["activeslam", "activeslam.testing"])
def test_every_name_a_package_exports_is_listed_on_its_page(package):
    text = (API / f"{package}.md").read_text(encoding="utf-8")
    for name in importlib.import_module(package).__all__:
        assert re.search(rf"[.`]{re.escape(name)}[`\s]", text), f"docs/api/{package}.md does not list {name}"


def test_the_readme_builds_the_docs_as_ci_does():
    readme = (ROOT / "README.md").read_text(encoding="utf-8")
    (command,) = [c for c in re.findall(r"```bash\n(.*?)\n```", readme, re.S) if "sphinx" in c]
    assert "-W --keep-going -b html docs docs/_build/html" in command
    assert command in (ROOT / ".ci" / "run").read_text(encoding="utf-8")
    extras = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))["project"]
    assert {re.split(r"[><=]", r)[0] for r in extras["optional-dependencies"]["docs"]} >= {
        "sphinx",
        "myst-parser",
        "furo",
        "sphinx-gallery",
    }
    assert "docs/_build/" in (ROOT / ".gitignore").read_text(encoding="utf-8").splitlines()


def test_every_gallery_script_says_what_it_shows():
    """sphinx-gallery needs a title: a docstring whose first line is underlined."""
    for script in sorted((ROOT / "examples").glob("*.py")):
        lines = script.read_text(encoding="utf-8").split('"""', 2)[1].strip().splitlines()
        assert len(lines) > 2, script.name
        assert set(lines[1]) == {"="}, script.name
        assert len(lines[1]) >= len(lines[0]), script.name


def test_every_unrun_gallery_script_has_a_thumbnail_and_no_block_shows_a_repr():
    """A script that does not run when the site is built draws nothing: its thumbnail is a
    figure of the docs (not the gallery's placeholder); a block that ends on a call such as
    ``ax.legend()`` shows its figure, not the returned object's repr."""
    conf = (ROOT / "docs" / "conf.py").read_text(encoding="utf-8")
    assert '"capture_repr": ()' in conf
    for script in sorted((ROOT / "examples").glob("*.py")):
        found = re.search(r'^# sphinx_gallery_thumbnail_path = "(.+)"$', script.read_text("utf-8"), re.M)
        if script.name.startswith("plot_"):
            continue
        assert found, script.name
        assert (ROOT / "docs" / found[1]).is_file(), script.name
