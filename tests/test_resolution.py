"""Names are resolved at the edges: an explicit registry is honoured everywhere, factories
get built objects, searches refuse what they cannot finish, and stochastic planners get a
stream of the run's seed."""

from __future__ import annotations

import numpy as np
import pluggy
import pytest

from activeslam import (
    ConfigurationError,
    ObjectiveSpec,
    PlannerCapabilities,
    PlannerSpec,
    PlanResult,
    Registry,
    get_objective,
    get_planner,
    get_plugin_manager,
    hookimpl,
    load_scenario,
    simulate,
)
from activeslam.errors import SearchTooLargeError
from activeslam.runs import RunSpec, run_spec
from activeslam.simulate import initial_belief
from activeslam.sweepfile import sweep_from_tables


class Doubled:
    """An objective only a custom registry knows: twice the trace."""

    name = "doubled"

    def __call__(self, covs: np.ndarray) -> np.ndarray:
        return 2.0 * np.trace(covs, axis1=-2, axis2=-1)


class Sampler:
    """A stochastic planner: a uniformly random row of ``U`` at every step."""

    name = "sampler"

    def __init__(self) -> None:
        self.rng: np.random.Generator | None = None

    def use_rng(self, rng: np.random.Generator) -> None:
        self.rng = rng

    def plan(self, belief, steps_left, problem):
        assert self.rng is not None, "simulate hands a stochastic planner its stream first"
        index = int(self.rng.integers(problem.controls.shape[0]))
        return PlanResult.from_indices(problem, (index,), objective=None, nodes=0, seconds=0.0)


class ExtraPlugin:
    @hookimpl
    def activeslam_register_objectives(self):
        return [ObjectiveSpec("doubled", Doubled, "twice trace(P)")]

    @hookimpl
    def activeslam_register_planners(self):
        return [
            PlannerSpec("sampler", Sampler, "a random control", PlannerCapabilities(stochastic=True)),
            PlannerSpec("not_a_planner", lambda: {}, "returns no planner", PlannerCapabilities()),
        ]


@pytest.fixture(scope="module")
def registry() -> Registry:
    manager: pluggy.PluginManager = get_plugin_manager(autoload=False)
    manager.register(ExtraPlugin(), name="extra")
    return Registry(manager)


def test_an_explicit_registry_resolves_a_planners_objective(registry):
    planner = registry.create("planner", "greedy", objective="doubled")
    assert isinstance(planner.objective, Doubled)
    with pytest.raises(ConfigurationError, match="unknown objective 'doubled'"):
        get_planner("greedy", objective="doubled")  # the default registry has no such objective


def test_a_planner_gets_the_default_objective_as_an_object(registry):
    assert registry.create("planner", "hybrid").objective.name == "trace"
    given = get_objective("logdet")
    assert get_planner("mpc", objective=given).objective is given
    with pytest.raises(
        ConfigurationError, match="option objective must be an objective's name or an Objective"
    ):
        get_planner("greedy", objective=3)


def test_a_factory_must_build_its_kind(registry):
    with pytest.raises(ConfigurationError, match=r"planner 'not_a_planner'.*is not a Planner"):
        registry.create("planner", "not_a_planner")


def test_runs_and_sweeps_use_the_registry_they_are_given(registry):
    spec = RunSpec("paper-3", "greedy", steps=2, seed=0, objective="doubled").resolved(registry)
    summary = run_spec(spec, registry)
    assert summary.final_objectives["doubled"] == pytest.approx(2 * summary.final_trace)
    tables = {"scenarios": ["paper-3"], "planners": ["greedy"], "objectives": ["doubled"], "seeds": 2}
    assert len(sweep_from_tables(tables, registry=registry).runs) == 2


def test_a_stochastic_planner_gets_a_stream_of_the_runs_seed(registry):
    scenario = load_scenario("paper-7")
    sampler = registry.create("planner", "sampler")
    first, again, other = (simulate(scenario, sampler, steps=30, seed=s) for s in (4, 4, 5))
    assert first.control_indices.tolist() == again.control_indices.tolist()
    assert first.control_indices.tolist() != other.control_indices.tolist()
    assert sampler.rng is None  # simulate used a private copy


def test_simulate_takes_a_planner_not_a_name():
    with pytest.raises(ConfigurationError, match="planner must be a Planner"):
        simulate(load_scenario("paper-3"), "greedy")  # type: ignore[arg-type]


@pytest.mark.parametrize("name", ["mpc", "nstep"])
def test_an_exhaustive_search_over_the_limit_is_refused_at_once(name):
    scenario = load_scenario("paper-3")
    with pytest.raises(SearchTooLargeError, match=r"3\^50 control sequences .* max_nodes = 5e\+07"):
        get_planner(name).plan(initial_belief(scenario), 50, scenario.problem)
    small = get_planner(name, max_nodes=38)  # 3 + 9 + 27 = 39 nodes for three steps
    with pytest.raises(SearchTooLargeError, match="39 nodes"):
        small.plan(initial_belief(scenario), 3, scenario.problem)
    assert get_planner(name, max_nodes=39).plan(initial_belief(scenario), 3, scenario.problem).nodes == 39
