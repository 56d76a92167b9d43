"""The docs' option tables are generated from the components' declarations, and the
example plugin that docs/plugins.md walks through declares its options.

Run ``python tests/test_docs_options.py`` to print the generated tables for pasting.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from activeslam import Registry, get_plugin_manager
from activeslam.options import Option
from helpers import module_from_file

ROOT = Path(__file__).resolve().parents[1]
REGISTRY = Registry(get_plugin_manager(autoload=False))
TABLES = {
    "docs/planners.md": ("planner",),
    "docs/scenarios.md": ("motion_model", "sensor_model"),
}
"""Each page with a generated option table, and the kinds of component it lists."""


def default_text(option: Option) -> str:
    if option.required:
        return "required"
    if option.default is None:
        return "unset"
    value = option.default.tolist() if hasattr(option.default, "tolist") else option.default
    return f"`{json.dumps(list(value) if isinstance(value, tuple) else value)}`"


def render_option_table(kinds: tuple[str, ...]) -> str:
    """One row per option of every built-in component of ``kinds``, from its declaration."""
    rows = ["| component | option | default | takes | what it does |", "| --- | --- | --- | --- | --- |"]
    for entry in REGISTRY.listing():
        if entry.kind not in kinds:
            continue
        for i, option in enumerate(REGISTRY.options(entry.spec)):
            component = f"`{entry.spec.name}`" if i == 0 else ""
            cells = [component, f"`{option.name}`", default_text(option), option.describe(), option.doc]
            rows.append(f"| {' | '.join(cells)} |")
    return "\n".join(rows)


def generated(page: str) -> str:
    found = re.search(
        r"<!-- begin options [^>]*-->\n(.*?)\n<!-- end options -->", (ROOT / page).read_text("utf-8"), re.S
    )
    assert found, f"{page} has no generated option table"
    return found.group(1).strip()


@pytest.mark.parametrize("page", TABLES)
def test_the_option_table_is_generated_from_the_declarations(page):
    expected = render_option_table(TABLES[page])
    assert generated(page) == expected, f"regenerate the option table of {page}:\n\n{expected}"


def test_the_example_plugin_declares_its_options():
    """docs/plugins.md lists the example plugin's module (a test holds it equal to the
    file); loaded from its file, its planner's options are declared and checked."""
    path = ROOT / "examples" / "plugin-example" / "src" / "activeslam_plugin_example" / "beam.py"
    module = module_from_file("declared_beam_search", path)
    spec = module.activeslam_register_planners()[0]
    options = {o.name: o for o in REGISTRY.options(spec)}
    assert options["width"].describe() == "integer ≥ 1"
    assert options["objective"].default == "trace"
    planner = REGISTRY.build(spec, width=2)
    assert (planner.width, planner.horizon, planner.objective.name) == (2, 3, "trace")
    with pytest.raises(ValueError, match="beam_search': width must be at least 1, got 0"):
        REGISTRY.build(spec, width=0)


if __name__ == "__main__":
    for page, kinds in TABLES.items():
        print(f"{page}:\n\n{render_option_table(kinds)}\n")
