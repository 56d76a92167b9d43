"""A tiny TOML writer for the tests' scenario tables (flat tables of scalars and arrays)."""

from __future__ import annotations

import json


def _value(value) -> str:
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, str):
        return json.dumps(value)
    if isinstance(value, list):
        return "[" + ", ".join(_value(v) for v in value) + "]"
    return repr(float(value)) if isinstance(value, float) else str(value)


def dumps(document: dict) -> str:
    lines = []
    for table, content in document.items():
        lines.append(f"[{table}]")
        lines.extend(f"{key} = {_value(value)}" for key, value in content.items())
        lines.append("")
    return "\n".join(lines)
