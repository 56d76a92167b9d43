"""The beam-search planner passes activeslam's conformance kit and finds what it should."""

from __future__ import annotations

import math

from activeslam_plugin_example import BeamSearch
from hypothesis import given, settings

from activeslam import get_objective
from activeslam.lookahead import LookaheadEngine
from activeslam.registry import default_registry
from activeslam.testing import parametrize_with_checks
from activeslam.testing.numerics import ROLLOUT_TOLERANCE
from activeslam.testing.strategies import beliefs, planning_problems

SPEC = default_registry().spec("planner", "beam_search")
"""Found through the entry point: collection fails at once, naming the known planners, if
the plugin is not installed (or ``ACTIVESLAM_DISABLE_PLUGIN_AUTOLOAD`` is set)."""


@parametrize_with_checks([SPEC, BeamSearch(width=1, horizon=2, objective=get_objective("logdet"))])
def test_beam_search_passes_the_kit(component, check):
    check(component)


def test_the_registry_names_this_distribution_as_its_origin():
    entry = default_registry().components("planner")["beam_search"]
    assert entry.origin == "activeslam-plugin-example 0.1.0"


@settings(max_examples=30)
@given(belief=beliefs(max_landmarks=3), problem=planning_problems(max_controls=3))
def test_a_wide_enough_beam_is_an_exhaustive_search(belief, problem):
    """Width |U|^(N−1) keeps every prefix, so the beam finds the engine's optimum."""
    count = problem.controls.shape[0]
    planner = BeamSearch(width=count**2, horizon=3, objective=get_objective("trace"))
    found = planner.plan(belief, 3, problem)
    best = LookaheadEngine(problem, planner.objective).search(belief, 3)
    assert math.isclose(found.objective, best.objective, rel_tol=ROLLOUT_TOLERANCE)
