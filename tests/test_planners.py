"""The paper's planners: their identities, Lemma 3, Lemma 1 for N = 2, and the CLI."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from activeslam import get_objective, get_planner, load_scenario, simulate
from activeslam.cli import main
from activeslam.lookahead import LookaheadEngine
from activeslam.scenario import scenario_from_tables
from activeslam.simulate import initial_belief
from activeslam.testing.strategies import beliefs, scenarios
from tolerances import EXACT_TOLERANCE

OBJECTIVES = [
    "trace",
    "trace_per_state",
    "logdet",
    "max_eig",
    "landmark_trace",
    "landmark_trace_per_state",
    "landmark_logdet",
    "landmark_max_eig",
]


def controls_of(scenario, planner, seed=0):
    return simulate(scenario, planner, seed=seed).control_indices.tolist()


@settings(max_examples=20)
@given(scenario=scenarios(max_controls=3), seed=st.integers(0, 1000))
def test_planner_identities_in_closed_loop(scenario, seed):
    """greedy = nstep with N = 1; hybrid with N0 ≥ N = mpc; hybrid with N0 = 1 = greedy."""
    greedy = controls_of(scenario, get_planner("greedy"), seed)
    assert controls_of(scenario, get_planner("hybrid", horizon=1), seed) == greedy
    assert controls_of(scenario, get_planner("hybrid", horizon=scenario.steps), seed) == (
        controls_of(scenario, get_planner("mpc"), seed)
    )
    one_step = scenario_from_tables({**scenario.document, "run": {**scenario.document["run"], "steps": 1}})
    assert controls_of(one_step, get_planner("nstep"), seed) == controls_of(
        one_step, get_planner("greedy"), seed
    )


@settings(max_examples=25)
@given(belief=beliefs(max_landmarks=3), steps_left=st.integers(1, 3))
def test_greedy_decision_equals_nstep_with_horizon_one(belief, steps_left):
    problem = load_scenario("paper-3").problem
    greedy = get_planner("greedy").plan(belief, steps_left, problem)
    nstep = get_planner("nstep").plan(belief, 1, problem)
    assert greedy.sequence_indices == nstep.sequence_indices
    assert greedy.objective == nstep.objective


def final_trace(scenario, name, **options):
    return simulate(scenario, get_planner(name, **options), seed=0).final_trace


@settings(max_examples=20)
@given(scenario=scenarios(truth_noise=False, exact_belief=True, max_controls=3, limited_range=None))
def test_lemma_3_mpc_equals_nstep_and_beats_greedy(scenario):
    """Assumptions II and III hold: tr(P^new) = tr(P^Nstep) ≤ tr(P^greedy)."""
    mpc = final_trace(scenario, "mpc")
    nstep = final_trace(scenario, "nstep")
    greedy = final_trace(scenario, "greedy")
    assert mpc == pytest.approx(nstep, rel=EXACT_TOLERANCE)
    assert nstep <= greedy * (1 + EXACT_TOLERANCE)


@settings(max_examples=20)
@given(scenario=scenarios(truth_noise=True, max_controls=4, limited_range=False), seed=st.integers(0, 10**6))
def test_lemma_1_for_two_steps(scenario, seed):
    """N = 2, truth noise, all landmarks visible: tr(P^new) ≤ tr(P^Nstep) on the same seed."""
    two = scenario_from_tables({**scenario.document, "run": {**scenario.document["run"], "steps": 2}})
    mpc = simulate(two, get_planner("mpc"), seed=seed)
    nstep = simulate(two, get_planner("nstep"), seed=seed)
    assert mpc.control_indices[0] == nstep.control_indices[0]
    assert mpc.final_trace <= nstep.final_trace * (1 + EXACT_TOLERANCE)


def test_the_same_planner_instance_gives_the_same_run_twice():
    scenario = load_scenario("paper-3")
    planner = get_planner("nstep")
    first = simulate(scenario, planner, steps=5, seed=1)
    second = simulate(scenario, planner, steps=5, seed=1)
    np.testing.assert_array_equal(first.control_indices, second.control_indices)


def test_nstep_applies_its_first_plan_open_loop():
    scenario = load_scenario("paper-3")
    planned = get_planner("nstep").plan(initial_belief(scenario, 4), 5, scenario.problem)
    run = simulate(scenario, get_planner("nstep"), steps=5, seed=4)
    assert tuple(run.control_indices.tolist()) == planned.sequence_indices


def test_plan_command_objective_is_the_minimum_over_all_sequences(capsys):
    assert main(["plan", "paper-7", "--planner", "nstep", "--steps-left", "3", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert {"sequence", "sequence_indices", "objective", "nodes", "seconds"} <= set(record)
    assert len(record["sequence"]) == len(record["sequence_indices"]) == 3
    scenario = load_scenario("paper-7")
    engine = LookaheadEngine(scenario.problem, get_objective("trace"))
    belief = initial_belief(scenario, 0)
    values = {s: engine.evaluate(belief, s) for s in itertools.product(range(7), repeat=3)}
    assert record["objective"] == pytest.approx(min(values.values()), rel=EXACT_TOLERANCE)
    assert values[tuple(record["sequence_indices"])] == pytest.approx(
        record["objective"], rel=EXACT_TOLERANCE
    )
    assert record["nodes"] == 7 + 7**2 + 7**3


def test_plan_command_greedy_objective_is_that_of_one_step(capsys):
    assert main(["plan", "paper-3", "--planner", "greedy", "--steps-left", "5", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    scenario = load_scenario("paper-3")
    engine = LookaheadEngine(scenario.problem, get_objective("trace"))
    assert len(record["sequence"]) == 1
    assert record["objective"] == pytest.approx(
        engine.evaluate(initial_belief(scenario, 0), record["sequence_indices"]), rel=EXACT_TOLERANCE
    )


@pytest.mark.parametrize(
    "argv",
    [
        ["--planner", "mpc"],
        ["--planner", "greedy"],
        ["--planner", "nstep"],
        ["--planner", "hybrid", "-o", "horizon=3"],
        ["--planner", "receding", "-o", "horizon=3"],
        ["--planner", "greedy", "-o", "objective=logdet"],
    ],
)
def test_simulate_accepts_every_planner(capsys, argv):
    assert main(["simulate", "paper-3", *argv, "--steps", "8", "--seed", "0", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert len(record["controls"]) == 8


def test_plugins_lists_the_eleven_built_in_planners_and_the_objectives(capsys):
    assert main(["plugins", "--json"]) == 0
    entries = json.loads(capsys.readouterr().out)
    planners = {e["name"] for e in entries if e["kind"] == "planner"}
    objectives = {e["name"] for e in entries if e["kind"] == "objective"}
    assert planners >= {
        *("circular", "greedy", "nstep", "mpc", "hybrid", "receding"),
        *("explore", "lawnmower", "waypoints", "adaptive", "continuous"),
    }
    assert set(OBJECTIVES) <= objectives


@pytest.mark.parametrize(
    ("name", "options", "message"),
    [
        ("greedy", {"objective": "volume"}, "unknown objective 'volume'"),
        ("hybrid", {"horizon": 0}, "horizon must be at least 1"),
        ("mpc", {"max_memory_mb": -1}, "max_memory_mb must be positive"),
        ("receding", {"horizon": "long"}, "horizon must be an integer"),
    ],
)
def test_bad_planner_options_are_clear(name, options, message):
    from activeslam import ConfigurationError

    with pytest.raises(ConfigurationError, match=message):
        get_planner(name, **options)


def test_landmark_objectives_of_the_robot_alone_cost_nothing():
    """An empty landmark block costs 0 (monotonicity is the conformance kit's check)."""
    for name in OBJECTIVES:
        if name.startswith("landmark_"):
            assert get_objective(name)(np.eye(3)[None])[0] == 0.0, name
