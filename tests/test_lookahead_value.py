"""The value of looking ahead: nodes per decision, regret per decision, the adaptive planner."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest

from activeslam import ConfigurationError, get_objective, get_planner, load_scenario, simulate
from activeslam.cli import main
from activeslam.errors import SweepError
from activeslam.executors import run_sweep
from activeslam.lookahead import LookaheadEngine
from activeslam.lookahead_value import (
    PREDICTORS,
    DecisionRegret,
    RegretRecorder,
    one_step_objectives,
    predicted_belief,
)
from activeslam.observers import OnStep
from activeslam.planning import start_run
from activeslam.report import Report, format_report
from activeslam.simulate import initial_belief
from activeslam.store import ResultStore
from activeslam.sweepfile import load_sweep, sweep_from_tables
from tolerances import EXACT_TOLERANCE

PAPER_3_NODES = {  # |U| = 3: one step 3 nodes, two 3 + 9, three 3 + 9 + 27
    "circular": [0, 0, 0, 0],
    "greedy": [3, 3, 3, 3],
    "hybrid": [39, 39, 12, 3],
    "receding": [39, 39, 39, 39],
    "mpc": [120, 39, 12, 3],
    "nstep": [120, 0, 0, 0],
}


@pytest.mark.parametrize(("planner", "nodes"), PAPER_3_NODES.items())
def test_a_run_records_the_nodes_of_every_decision(planner, nodes):
    run = simulate(load_scenario("paper-3"), get_planner(planner), steps=4, seed=1)
    assert run.nodes.tolist() == nodes
    assert run.to_dict()["nodes"] == nodes


def test_simulate_json_gives_nodes_per_decision(capsys):
    assert main(["simulate", "paper-3", "--planner", "hybrid", "--steps", "4", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["nodes"] == PAPER_3_NODES["hybrid"]


def test_the_store_keeps_nodes_and_the_report_gives_their_mean_per_decision(tmp_path):
    tables = {"scenarios": ["paper-3"], "planners": ["greedy", "hybrid"], "steps": 4, "seeds": 2}
    with ResultStore(tmp_path / "r.sqlite") as store:
        run_sweep(sweep_from_tables(tables), store, workers=1)
    with ResultStore(tmp_path / "r.sqlite", read_only=True) as store:
        outcomes = store.outcomes()
    assert sorted(o.nodes for o in outcomes) == [PAPER_3_NODES["greedy"]] * 2 + [PAPER_3_NODES["hybrid"]] * 2
    report = Report.of(outcomes)
    means = {row["planner"]: row["mean_nodes_per_decision"] for row in report.rows()}
    assert means == {"greedy": 3.0, "hybrid": pytest.approx((39 + 39 + 12 + 3) / 4)}
    assert "nodes/decision" in format_report(report)
    assert "23.25" in format_report(report)


def test_regret_compares_greedys_own_rollout_with_the_exhaustive_optimum():
    scenario = load_scenario("paper-3")
    run = simulate(scenario, get_planner("circular"), steps=6, seed=1, observers=[RegretRecorder(3)])
    engine = LookaheadEngine(scenario.problem, get_objective("trace"))
    assert [r.horizon for r in run.regret] == [3, 3, 3, 3, 2, 1]
    assert any(r.regret > 0 for r in run.regret)
    assert any(r.differs for r in run.regret)
    for k, record in enumerate(run.regret):
        belief = beliefs_of(scenario, "circular", 6, 1)[k]
        optimum = engine.search(belief, record.horizon)
        greedy, state = [], belief
        for _ in range(record.horizon):  # greedy's choices, each a one-step search
            greedy.append(engine.search(state, 1).indices[0])
            state = predicted_belief(engine, state, greedy[-1])
        assert record.optimal_objective == optimum.objective
        assert record.greedy_objective == pytest.approx(engine.evaluate(belief, greedy), rel=EXACT_TOLERANCE)
        assert (record.greedy_first, record.optimal_first) == (greedy[0], optimum.indices[0])
        assert record.regret >= -EXACT_TOLERANCE * record.optimal_objective
    assert [
        r.horizon
        for r in simulate(scenario, get_planner("greedy"), steps=3, observers=[RegretRecorder(5)]).regret
    ] == [
        3,
        2,
        1,
    ]


def beliefs_of(scenario, planner, steps, seed):
    seen = []
    simulate(
        scenario,
        get_planner(planner),
        steps=steps,
        seed=seed,
        observers=[OnStep(lambda k, b: seen.append(b))],
    )
    return seen


def test_without_the_option_no_regret_is_recorded_and_a_bad_horizon_is_refused(capsys):
    run = simulate(load_scenario("paper-3"), get_planner("greedy"), steps=2)
    assert run.regret is None
    assert run.to_dict()["regret"] is None
    with pytest.raises(ConfigurationError, match="regret_horizon"):
        simulate(load_scenario("paper-3"), get_planner("greedy"), steps=2, observers=[RegretRecorder(0)])
    assert main(["simulate", "paper-3", "--planner", "greedy", "--steps", "2", "--regret-horizon", "0"]) == 2
    assert "argument --regret-horizon: must be at least 1" in capsys.readouterr().err


def test_simulate_json_gives_one_regret_entry_per_decision(capsys):
    argv = ["simulate", "paper-3", "--planner", "hybrid", "--steps", "4", "--regret-horizon", "2", "--json"]
    assert main(argv) == 0
    regret = json.loads(capsys.readouterr().out)["regret"]
    assert [r["horizon"] for r in regret] == [2, 2, 2, 1]
    assert set(regret[0]) >= {"greedy_objective", "optimal_objective", "regret", "differs", "predictors"}
    assert set(regret[0]["predictors"]) == set(PREDICTORS)


def test_a_sweep_with_regret_horizon_stores_it_and_the_report_summarises_it(tmp_path):
    tables = {"scenarios": ["paper-3"], "planners": ["greedy"], "steps": 6, "seeds": 2, "regret_horizon": 3}
    sweep = sweep_from_tables(tables)
    assert {spec.regret_horizon for spec in sweep.runs} == {3}
    without = {k: v for k, v in tables.items() if k != "regret_horizon"}
    assert not {s.key for s in sweep_from_tables(without).runs} & {s.key for s in sweep.runs}
    with ResultStore(tmp_path / "r.sqlite") as store:
        run_sweep(sweep, store, workers=1)
        outcomes = store.outcomes()
    assert all(len(o.regret) == 6 for o in outcomes)
    direct = simulate(
        load_scenario("paper-3"), get_planner("greedy"), steps=6, seed=0, observers=[RegretRecorder(3)]
    )
    stored = next(o for o in outcomes if o.spec.seed == 0)
    assert [r["regret"] for r in stored.regret] == [r.regret for r in direct.regret]
    (row,) = Report.of(outcomes).regret_rows()
    assert (row["runs"], row["decisions"], row["horizon"]) == (2, 12, 3)
    regrets = [r["regret"] for o in outcomes for r in o.regret]
    assert row["mean_regret"] == pytest.approx(sum(regrets) / 12)
    assert row["differs"] == sum(r["differs"] for o in outcomes for r in o.regret) / 12
    assert "Greedy's regret" in format_report(Report.of(outcomes))


@pytest.mark.parametrize(
    ("value", "says"),
    [(0, "regret_horizon must be"), ("3", "regret_horizon must be"), (True, "regret_horizon")],
)
def test_a_bad_regret_horizon_in_a_sweep_file_is_refused_naming_the_field(value, says):
    tables = {
        "scenarios": ["paper-3"],
        "planners": ["greedy"],
        "seeds": 1,
        "grid": [{"regret_horizon": value}],
    }
    with pytest.raises(SweepError, match=f"grid\\[0\\].{says}"):
        sweep_from_tables(tables)


THRESHOLDS = {"margin": (0.0, 1e300), "agreement": (0.0, 2.0)}
"""Thresholds that never and always deepen: ``margin`` is never negative and finite,
``agreement`` is 0 or 1."""


@pytest.mark.parametrize("keep_plan", [False, True])
@pytest.mark.parametrize("predictor", sorted(THRESHOLDS))
@pytest.mark.parametrize("scenario", ["paper-3", "paper-7"])
def test_adaptive_that_never_deepens_is_greedy_and_one_that_always_does_is_hybrid(
    scenario, predictor, keep_plan
):
    world = load_scenario(scenario)
    count = world.problem.controls.shape[0]
    never_threshold, always_threshold = THRESHOLDS[predictor]
    measured = count + (count + count**2 if predictor == "agreement" else 0)  # what the predictor costs
    greedy = simulate(world, get_planner("greedy"), steps=12, seed=2)
    options = {"predictor": predictor, "keep_plan": keep_plan}
    never = simulate(world, get_planner("adaptive", threshold=never_threshold, **options), steps=12, seed=2)
    assert never.control_indices.tolist() == greedy.control_indices.tolist()
    assert never.nodes.tolist() == [measured] * 11 + [count]  # the last decision has one step left
    hybrid = simulate(world, get_planner("hybrid", horizon=3), steps=12, seed=2)
    always = simulate(
        world,
        get_planner("adaptive", max_horizon=3, threshold=always_threshold, **options),
        steps=12,
        seed=2,
    )
    assert always.control_indices.tolist() == hybrid.control_indices.tolist()
    assert always.control_indices.tolist() != greedy.control_indices.tolist()
    extra = [measured] * 11 + [0]  # the first level and the predictor, where it searched deeper
    assert always.nodes.tolist() == [n + e for n, e in zip(hybrid.nodes.tolist(), extra, strict=True)]


def test_adaptive_deepens_only_where_the_predictor_says_contested():
    world = load_scenario("paper-3")
    belief = beliefs_of(world, "greedy", 3, 0)[1]
    engine = LookaheadEngine(world.problem, get_objective("trace"))
    margin = PREDICTORS["margin"].measure(engine, belief, one_step_objectives(engine, belief))
    below = get_planner("adaptive", predictor="margin", threshold=margin * 0.999).plan(
        belief, 10, world.problem
    )
    above = get_planner("adaptive", predictor="margin", threshold=margin * 1.001).plan(
        belief, 10, world.problem
    )
    assert (below.nodes, len(below.sequence_indices)) == (3, 1)
    assert (above.nodes, above.sequence_indices) == (3 + 39, engine.search(belief, 3).indices)
    agreeing = get_planner("adaptive", predictor="agreement", threshold=0.5).plan(belief, 10, world.problem)
    assert agreeing.nodes in (3 + 12, 3 + 12 + 39)


def test_adaptive_with_keep_plan_follows_its_last_deep_plan_where_not_contested():
    world = load_scenario("paper-3")
    first, second = beliefs_of(world, "hybrid", 3, 0)[:2]
    planner = get_planner("adaptive", predictor="margin", threshold=1e300, keep_plan=True)
    deep = planner.plan(first, 10, world.problem)
    assert (deep.nodes, len(deep.sequence_indices)) == (3 + 39, 3)
    planner.threshold = 0.0  # from now on no decision is contested
    followed = planner.plan(second, 9, world.problem)
    assert (followed.sequence_indices, followed.nodes) == (deep.sequence_indices[1:], 3)
    assert planner.plan(second, 8, world.problem).sequence_indices == deep.sequence_indices[2:]
    greedy = planner.plan(second, 7, world.problem)  # the plan is used up
    assert greedy.sequence_indices == get_planner("greedy").plan(second, 7, world.problem).sequence_indices


@pytest.mark.parametrize(
    ("options", "says"),
    [
        ({"keep_plan": "yes"}, "keep_plan must be true or false"),
        ({"predictor": "luck"}, "predictor must be one of margin, spread"),
        ({"max_horizon": 0}, "max_horizon must be at least 1"),
        ({"threshold": "high"}, "threshold"),
    ],
)
def test_adaptive_refuses_bad_options_in_one_line(options, says):
    with pytest.raises(ConfigurationError, match=says):
        get_planner("adaptive", **options)


def test_the_built_in_lookahead_value_sweep():
    sweep = load_sweep("lookahead-value")
    table_one = [s for s in sweep.runs if s.scenario in ("paper-3", "paper-7") and s.planner == "adaptive"]
    assert {s.seed for s in table_one} == set(range(20))
    assert {s.steps for s in table_one} == {50, 500}
    with_regret = [s for s in sweep.runs if s.regret_horizon]
    assert {(s.planner, s.regret_horizon, s.steps) for s in with_regret} == {("greedy", 3, 50)}
    assert len({s.scenario for s in with_regret}) == 8
    assert (sweep.baseline, sweep.metric) == ("greedy", "trace_per_state")


def test_a_predictor_undefined_at_a_decision_is_stored_as_null():
    record = DecisionRegret(3, 1.0, 0.5, 0, 1, {"bearing_ratio": float("nan"), "margin": 0.25})
    text = json.dumps(record.to_dict(), allow_nan=False)
    assert json.loads(text)["predictors"] == {"bearing_ratio": None, "margin": 0.25}
    assert (record.regret, record.differs) == (0.5, True)


@pytest.mark.parametrize("started", [True, False], ids=["start_run", "plan alone"])
def test_one_adaptive_instance_plans_another_problem_as_a_fresh_one(started):
    """``adaptive(keep_plan=true)`` once kept the rows of paper-7's ``U`` it planned,
    ``(6, 4, 3)``, and applied row 4 to a ``U`` of two rows (an IndexError). Its plan lives
    in its run now: a run started on the new problem, or a decision for another problem
    object, begins as a fresh instance does."""
    scenario = load_scenario("paper-7")
    belief, problem = initial_belief(scenario, 0), scenario.problem
    two = dataclasses.replace(problem, controls=problem.controls[[3, 4]])
    planner = get_planner("adaptive", keep_plan=True)
    assert planner.plan(belief, 20, problem).sequence_indices == (6, 4, 3)
    if started:
        start_run(planner, two, np.random.default_rng(0))
    fresh = get_planner("adaptive", keep_plan=True).plan(belief, 19, two)
    again = planner.plan(belief, 19, two)
    assert (again.sequence_indices, again.objective) == (fresh.sequence_indices, fresh.objective)
