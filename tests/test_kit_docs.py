"""docs/plugins.md tells the truth: its hook reference and table of checks are generated from
the code, its file listings are the example plugin's files, and CI runs its commands.

Run ``python tests/test_kit_docs.py`` to print the generated sections for pasting.
"""

from __future__ import annotations

import inspect
import re
from pathlib import Path

from activeslam import hookspecs
from activeslam.testing import registered_checks
from activeslam.testing import strategies as exported

ROOT = Path(__file__).resolve().parents[1]
PAGE = ROOT / "docs" / "plugins.md"
CI = ROOT / ".ci" / "run"


def markdown(text: str) -> str:
    """reStructuredText's inline code and roles as Markdown code."""
    text = re.sub(r":[a-z]+:`~?([^`]+)`", r"`\1`", text)
    return text.replace("``", "`")


def hooks() -> list:
    return [f for name, f in vars(hookspecs).items() if name.startswith("activeslam_") and callable(f)]


def render_hook_reference() -> str:
    """One section per hook: signature, docstring body, parameters and what it returns."""
    parts = []
    for hook in hooks():
        signature = inspect.signature(hook)
        parameters = ", ".join(
            f"{p.name}: {p.annotation}" if p.annotation is not p.empty else p.name
            for p in signature.parameters.values()
        )
        lines = (inspect.getdoc(hook) or "").splitlines()
        body, params, returns = [], [], ""
        for line in lines:
            stripped = line.strip()
            if stripped.startswith(":param "):
                name, _, text = stripped.removeprefix(":param ").partition(":")
                params.append(f"- `{name.strip()}`: {markdown(text.strip())}")
            elif stripped.startswith(":returns:"):
                returns = markdown(stripped.removeprefix(":returns:").strip())
            else:
                body.append(markdown(line))
        section = [
            f"### `{hook.__name__}()`",
            "",
            "```python",
            f"@hookimpl\ndef {hook.__name__}({parameters}) -> {signature.return_annotation}: ...",
            "```",
            "",
            "\n".join(body).strip(),
        ]
        if params:
            section += ["", "Parameters:", "", *params]
        section += ["", f"**Returns:** {returns}"]
        parts.append("\n".join(section))
    return "\n\n".join(parts)


def render_check_table() -> str:
    rows = ["| check | kind | runs when | property |", "| --- | --- | --- | --- |"]
    rows += [
        f"| `{c.name}` | {c.kind.replace('_', ' ')} | {c.when} | {markdown(c.summary)} |"
        for c in registered_checks()
    ]
    return "\n".join(rows)


def generated(name: str) -> str:
    """The text of the page between ``<!-- begin NAME -->`` and ``<!-- end NAME -->``."""
    found = re.search(
        rf"<!-- begin {name} [^>]*-->\n(.*?)\n<!-- end {name} -->", PAGE.read_text("utf-8"), re.S
    )
    assert found, f"docs/plugins.md has no generated section {name!r}"
    return found.group(1).strip()


def test_every_hook_is_documented():
    """Each hook's docstring has a summary, a ``:param:`` per argument and a ``:returns:``."""
    for hook in hooks():
        doc = inspect.getdoc(hook) or ""
        assert doc.splitlines()[0].strip(), hook.__name__
        assert ":returns:" in doc, hook.__name__
        for parameter in inspect.signature(hook).parameters:
            assert f":param {parameter}:" in doc, (hook.__name__, parameter)


def test_the_hook_reference_is_generated_from_hookspecs():
    assert len(hooks()) == 4
    expected = render_hook_reference()
    assert generated("hook-reference") == expected, f"regenerate the hook reference:\n\n{expected}"


def test_every_hook_named_in_the_page_exists():
    named = set(re.findall(r"\b(activeslam_[a-z_]+)\(\)", PAGE.read_text("utf-8")))
    assert named == {hook.__name__ for hook in hooks()}


def test_the_table_of_checks_is_generated_from_the_kit():
    expected = render_check_table()
    assert generated("checks") == expected, f"regenerate the table of checks:\n\n{expected}"


def test_every_exported_strategy_is_documented():
    text = PAGE.read_text("utf-8")
    for name in exported.__all__:
        assert f"`{name}(" in text, name


def file_listings() -> list[tuple[str, str]]:
    return re.findall(r"<!-- file: (\S+) -->\n```[a-z]*\n(.*?)```", PAGE.read_text("utf-8"), re.S)


def test_the_listings_are_the_example_plugins_files():
    listings = file_listings()
    assert {path for path, _ in listings} >= {
        "examples/plugin-example/pyproject.toml",
        "examples/plugin-example/src/activeslam_plugin_example/beam.py",
        "examples/plugin-example/tests/test_beam_search.py",
    }
    for path, text in listings:
        assert (ROOT / path).read_text("utf-8") == text, f"docs/plugins.md's listing of {path} is stale"


def commands_of_the_walkthrough() -> list[str]:
    walkthrough = PAGE.read_text("utf-8").split("## Writing a planner plugin", 1)[1].split("\n## ", 1)[0]
    blocks = re.findall(r"```bash\n(.*?)```", walkthrough, re.S)
    return [line.split("#")[0].strip() for block in blocks for line in block.splitlines() if line.strip()]


def normalised_ci_lines() -> list[str]:
    lines = []
    for line in CI.read_text("utf-8").splitlines():
        line = line.strip().strip("()")
        lines.append(line.replace("../../.venv/bin/", "").replace(".venv/bin/", ""))
    return lines


def test_ci_runs_every_command_of_the_walkthrough():
    commands = commands_of_the_walkthrough()
    assert len(commands) >= 4
    ci = normalised_ci_lines()
    for command in commands:
        assert any(command in line for line in ci), f".ci/run does not run {command!r}"


def test_ci_runs_the_lines_that_run_the_kit():
    section = PAGE.read_text("utf-8").split("### 5. Run the conformance kit", 1)[1]
    block = re.search(r"```python\n(.*?)```", section, re.S).group(1)
    lines = [line.replace('"', "'") for line in block.splitlines() if line.strip()]
    assert lines[-1].startswith("check_planner(")
    assert f'python -c "{"; ".join(lines)}"' in normalised_ci_lines()


if __name__ == "__main__":
    print("<!-- begin hook-reference (generated from hookspecs.py by tests/test_kit_docs.py) -->")
    print(render_hook_reference())
    print("<!-- end hook-reference -->\n")
    print("<!-- begin checks (generated from activeslam.testing by tests/test_kit_docs.py) -->")
    print(render_check_table())
    print("<!-- end checks -->")
