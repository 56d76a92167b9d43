"""Small helpers shared by the tests: the conformance kit's own, so there is one implementation,
and scenario files that differ from a built-in in a few fields."""

from __future__ import annotations

import copy
import importlib.util
import os
from pathlib import Path
from types import ModuleType
from typing import Any

import tomli_w_free
from activeslam import load_scenario
from activeslam.testing.numerics import is_psd

__all__ = ["hypothesis_profile", "is_psd", "variant_scenario"]


BENCHMARKS = Path(__file__).resolve().parent.parent / "benchmarks"
"""The benchmark scripts' folder."""


def module_from_file(name: str, path: Path) -> ModuleType:
    """The Python file ``path`` loaded as a module named ``name`` (a benchmark script, an
    example plugin's file), without installing it."""
    spec = importlib.util.spec_from_file_location(name, path)
    assert spec is not None
    assert spec.loader is not None
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def hypothesis_profile() -> str:
    """The hypothesis profile of this test session: ``ACTIVESLAM_HYPOTHESIS_PROFILE`` if
    set, else ``ci`` when ``CI`` is set, else ``dev`` (profiles: tests/conftest.py)."""
    return os.environ.get("ACTIVESLAM_HYPOTHESIS_PROFILE") or ("ci" if os.environ.get("CI") else "dev")


def variant_scenario(path: Path, base: str, **changes: dict[str, Any]) -> Path:
    """Write to ``path`` built-in scenario ``base`` with the fields of each table in
    ``changes`` replaced (``sensor={"noise_std": [1e6, 1e6]}``); returns ``path``."""
    tables = copy.deepcopy({name: dict(table) for name, table in load_scenario(base).document.items()})
    for table, fields in changes.items():
        tables[table].update(fields)
    path.write_text(tomli_w_free.dumps(tables), encoding="utf-8")
    return path
