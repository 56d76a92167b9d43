"""A plugin plans with another rollout: the near-sighted example of docs/plugins.md is
``hybrid`` given an engine class of its own, and every search it makes is that engine's."""

from __future__ import annotations

from pathlib import Path
from types import ModuleType

import numpy as np
import pytest

from activeslam import get_objective, get_planner, load_scenario, simulate
from activeslam.lookahead import LookaheadEngine
from activeslam.registry import Registry, get_plugin_manager
from activeslam.simulate import initial_belief
from activeslam.testing import check_planner
from helpers import module_from_file
from tolerances import EXACT_TOLERANCE

EXAMPLE = Path(__file__).resolve().parents[1] / "examples" / "near_sighted_rollout.py"


def load_example() -> ModuleType:
    return module_from_file("near_sighted_rollout", EXAMPLE)


EXAMPLE_MODULE = load_example()


@pytest.fixture
def registry() -> Registry:
    manager = get_plugin_manager()
    manager.register(EXAMPLE_MODULE, name="near_sighted_example")
    return Registry(manager)


def test_it_searches_with_its_own_rollout(registry):
    """paper-7's landmarks are all in view, most beyond 4 m: the near-sighted prediction
    counts fewer observations, so it predicts a larger trace than the engine's own."""
    scenario = load_scenario("paper-7")
    belief, problem = initial_belief(scenario, 0), scenario.problem
    planner = registry.create("planner", "near_sighted", horizon=2)
    result = planner.plan(belief, 10, problem)
    run = planner.current_run
    assert isinstance(run.engine, EXAMPLE_MODULE.NearSightedEngine)
    own = EXAMPLE_MODULE.NearSightedEngine(problem, get_objective("trace")).search(belief, 2)
    plain = LookaheadEngine(problem, get_objective("trace")).search(belief, 2)
    assert result.sequence_indices == own.indices
    assert result.objective == pytest.approx(own.objective, rel=EXACT_TOLERANCE)
    assert result.objective > plain.objective * (1 + 1e-6)


def test_it_runs_in_closed_loop_where_hybrid_does(registry):
    scenario = load_scenario("paper-7")
    near = simulate(scenario, registry.create("planner", "near_sighted", horizon=2), steps=8, seed=1)
    hybrid = simulate(scenario, get_planner("hybrid", horizon=2), steps=8, seed=1)
    assert np.array_equal(near.nodes, hybrid.nodes)  # the same trees, searched with another rollout
    assert np.all(np.isfinite(near.trace))


def test_it_passes_the_kit(registry):
    outcomes = check_planner(registry.spec("planner", "near_sighted"), max_examples=10, registry=registry)
    assert {outcome.status for outcome in outcomes} == {"passed"}
