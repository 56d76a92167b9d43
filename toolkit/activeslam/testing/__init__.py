"""Tools for testing activeslam components: the conformance kit and hypothesis strategies.

- :mod:`activeslam.testing.conformance`: ``check_planner``, ``check_motion_model``,
  ``check_sensor_model``, ``check_objective``, ``parametrize_with_checks`` and the public
  ``check_*`` properties they run (re-exported here);
- :mod:`activeslam.testing.strategies`: ``beliefs()``, ``scenarios()``, ``control_sets()``
  and the other exported hypothesis strategies;
- :mod:`activeslam.testing.numerics`: finite differences, PSD tests and named tolerances.

Importing this package does not import pytest; only :func:`parametrize_with_checks` does.
"""

from __future__ import annotations

from .conformance import (
    Check,
    CheckOutcome,
    ConformanceError,
    check_motion_model,
    check_objective,
    check_planner,
    check_sensor_model,
    checks_for,
    parametrize_with_checks,
    registered_checks,
)

__all__ = [
    "Check",
    "CheckOutcome",
    "ConformanceError",
    "check_motion_model",
    "check_objective",
    "check_planner",
    "check_sensor_model",
    "checks_for",
    "parametrize_with_checks",
    "registered_checks",
]
