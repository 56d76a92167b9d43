"""Test settings: hypothesis profiles, no third-party plugins unless a test asks, and the
``slow`` marker of every process test and long run."""

from __future__ import annotations

import os

import pytest
from hypothesis import settings

from activeslam.registry import DISABLE_AUTOLOAD_ENV
from helpers import hypothesis_profile

os.environ.setdefault(DISABLE_AUTOLOAD_ENV, "1")

# hypothesis loads its built-in ``ci`` profile (derandomised, no deadline) when CI is set;
# the project's profiles extend it with an explicit example count. ``thorough`` runs on
# demand (ACTIVESLAM_HYPOTHESIS_PROFILE=thorough, see the README); tests/test_fuzz.py sets
# its own case counts by profile.
settings.register_profile("ci", settings.get_profile("ci"), max_examples=60)
settings.register_profile("dev", max_examples=30, deadline=None)
settings.register_profile("thorough", max_examples=400, deadline=None)
settings.load_profile(hypothesis_profile())


@pytest.hookimpl(tryfirst=True)  # before ``-m`` selects
def pytest_collection_modifyitems(items: list[pytest.Item]) -> None:
    """Marks ``slow`` every test marked ``process`` or ``long``: ``-m "not slow"`` leaves
    both out, ``-m "not process"`` or ``-m "not long"`` one of them."""
    for item in items:
        if item.get_closest_marker("process") or item.get_closest_marker("long"):
            item.add_marker(pytest.mark.slow)
