"""Small helpers shared by the tests: the conformance kit's own, so there is one implementation,
and scenario files that differ from a built-in in a few fields."""

from __future__ import annotations

import copy
import os
from pathlib import Path
from typing import Any

import tomli_w_free
from activeslam import load_scenario
from activeslam.testing.numerics import is_psd

__all__ = ["hypothesis_profile", "is_psd", "variant_scenario"]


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
