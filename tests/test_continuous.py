"""Continuous controls: the scenario box, the refinement, the ``continuous`` planner, the CLI."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from scipy.optimize import minimize

from activeslam import (
    ConfigurationError,
    get_objective,
    get_planner,
    get_sensor_model,
    load_scenario,
    simulate,
)
from activeslam.cli import main
from activeslam.errors import ScenarioError
from activeslam.lookahead import LookaheadEngine
from activeslam.planning import PlanningProblem
from activeslam.refine import RELATIVE_STEP, refine, value_and_gradient
from activeslam.simulate import initial_belief
from activeslam.testing.strategies import beliefs, planning_problems
from helpers import variant_scenario
from tolerances import EXACT_TOLERANCE

FORWARD_DIFFERENCE_TOLERANCE = 1e-2
"""Relative agreement of a forward difference (error of order its step) with a central one."""

OPTIMUM_TOLERANCE = 1e-6
"""Relative agreement of two L-BFGS-B runs on one objective whose gradients differ in
rounding only (both forward differences with the same steps)."""


def visible_along(engine, belief, controls):
    """``(L, m)`` the belief's landmarks seen from each pose along one sequence."""
    return engine.visible(
        engine.walk(belief.robot_mean, np.asarray(controls)[None])[0], belief.landmark_means
    )


def exact_objective(scenario, controls, objective="trace", seed=0):
    """The engine's rollout of ``controls``, its covariance formed, then the objective: the
    path that neither the search nor the refinement takes."""
    engine = LookaheadEngine(scenario.problem, get_objective(objective))
    rolled = engine.roll(initial_belief(scenario, seed), np.asarray(controls)[None], covariances=True)
    cov = rolled.covariances[0, -1]
    return float(get_objective(objective)(cov[None])[0])


def boxed(tmp_path, base="paper-3", **controls):
    return variant_scenario(tmp_path / "boxed.toml", base, controls=controls)


# --------------------------------------------------------------------------------------
# The box in scenario files


def test_a_box_around_the_set_is_read(tmp_path):
    scenario = load_scenario(boxed(tmp_path, lower=[0.5, -0.6], upper=[1.5, 0.6]))
    lower, upper = scenario.problem.box
    assert lower.tolist() == [0.5, -0.6]
    assert upper.tolist() == [1.5, 0.6]
    assert load_scenario("paper-3").problem.box is None


@pytest.mark.parametrize(
    ("controls", "message"),
    [
        (
            {"lower": [0.5, 0.7], "upper": [1.5, 0.6]},
            r"controls\.lower\[1\] = 0\.7 is above controls\.upper\[1\]",
        ),
        ({"lower": [0.5, -0.3], "upper": [1.5, 0.6]}, r"row 0, \[1\.0, -0\.4\], lies outside the box"),
        ({"lower": [1.2, -0.6], "upper": [1.5, 0.6]}, r"lies outside the box controls\.lower"),
        ({"lower": [0.5, -0.6]}, r"controls\.upper: a box of controls needs both"),
        ({"upper": [1.5, 0.6]}, r"controls\.lower: a box of controls needs both"),
        ({"lower": [0.5], "upper": [1.5, 0.6]}, r"controls\.lower must have shape \(2\)"),
        ({"lower": [0.5, -0.6], "upper": [1.5, "x"]}, r"controls\.upper must be an array of numbers"),
    ],
)
def test_a_bad_box_is_one_line_naming_file_and_field(tmp_path, controls, message):
    path = boxed(tmp_path, **controls)
    with pytest.raises(ScenarioError, match=message) as caught:
        load_scenario(path)
    text = str(caught.value)
    assert text.startswith(f"{path}: ")
    assert "\n" not in text


def test_the_problem_checks_its_box_too():
    problem = load_scenario("paper-3").problem
    with pytest.raises(ConfigurationError, match="give both lower and upper"):
        PlanningProblem(problem.motion, problem.sensor, problem.controls, np.array([0.5, -1.0]))
    with pytest.raises(ConfigurationError, match="the box is empty"):
        PlanningProblem(problem.motion, problem.sensor, problem.controls, np.array([2.0, -1.0]), np.ones(2))
    with pytest.raises(ConfigurationError, match=r"controls\.upper must be 2 finite numbers"):
        PlanningProblem(problem.motion, problem.sensor, problem.controls, np.zeros(2), np.array([np.inf, 1]))


# --------------------------------------------------------------------------------------
# The planner


def test_plan_command_returns_a_refined_sequence_in_the_box(capsys, tmp_path):
    """The issue's acceptance: the sequence lies in the box, its objective is the engine's
    exact rollout, never above the exhaustive optimum of the same horizon."""
    path = boxed(tmp_path, lower=[0.5, -0.6], upper=[1.5, 0.6])
    assert main(["plan", str(path), "--planner", "continuous", "--steps-left", "4", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    scenario = load_scenario(path)
    sequence = np.array(record["sequence"])
    assert sequence.shape == (3, 2)  # N0 = 3 of the 4 steps left
    assert scenario.problem.in_box(sequence)
    assert record["sequence_indices"] is None
    assert record["control"] == record["sequence"][0]
    assert record["objective"] == pytest.approx(exact_objective(scenario, sequence), rel=EXACT_TOLERANCE)
    engine = LookaheadEngine(scenario.problem, get_objective("trace"))
    optimum = engine.search(initial_belief(scenario, 0), 3).objective
    assert record["discrete_objective"] == pytest.approx(optimum, rel=EXACT_TOLERANCE)
    assert record["objective"] < optimum  # the box's faster speeds gain here
    assert isinstance(record["iterations"], int)
    assert record["iterations"] >= 1


def test_refinement_finds_scipys_own_optimum(tmp_path):
    """The batched forward differences lead L-BFGS-B where scipy's own finite differences
    of the same objective do (a wrong gradient would stop elsewhere)."""
    scenario = load_scenario(boxed(tmp_path, lower=[0.5, -0.6], upper=[1.5, 0.6]))
    problem, belief = scenario.problem, initial_belief(scenario, 0)
    engine = LookaheadEngine(problem, get_objective("trace"))
    start = problem.controls[list(engine.search(belief, 4).indices)]
    ours = refine(engine, belief, start, *problem.box, iterations=200)
    theirs = minimize(
        lambda x: float(engine.evaluate_controls(belief, x.reshape(1, 4, 2))[0]),
        start.ravel(),
        method="L-BFGS-B",
        bounds=list(zip(np.tile(problem.lower, 4), np.tile(problem.upper, 4), strict=True)),
        options={"maxiter": 200, "ftol": 1e-8, "gtol": 1e-8},
    )
    assert ours.objective == pytest.approx(theirs.fun, rel=OPTIMUM_TOLERANCE)
    assert ours.objective < ours.start_objective


def test_where_visibility_changes_the_objective_is_still_the_exact_rollout(tmp_path):
    """With a 9.5 m range, landmarks leave and enter the view along the sequence, and the
    refinement ends on other visible sets than its discrete start: the objective jumps on
    the way. The returned objective is the engine's exact rollout of the returned controls
    all the same, and below the discrete optimum."""
    path = variant_scenario(
        tmp_path / "ranged.toml",
        "paper-3",
        sensor={"max_range": 9.5},
        controls={"lower": [0.5, -0.6], "upper": [1.5, 0.6]},
    )
    scenario = load_scenario(path)
    belief = initial_belief(scenario, 0)
    result = get_planner("continuous", horizon=4).plan(belief, 4, scenario.problem)
    engine = LookaheadEngine(scenario.problem, get_objective("trace"))
    found = engine.search(belief, 4)
    seen = visible_along(engine, belief, result.sequence)
    start_seen = visible_along(engine, belief, scenario.problem.controls[list(found.indices)])
    assert len({tuple(row) for row in seen}) > 1, "the case must cross a visibility change"
    assert (seen != start_seen).any(), "the refinement must end on other visible sets"
    assert result.objective == pytest.approx(exact_objective(scenario, result.sequence), rel=EXACT_TOLERANCE)
    assert result.objective < found.objective


def test_the_gradient_is_that_of_the_smooth_piece_at_a_range_limit():
    """Landmark 0 is 1e-12 m beyond the range at the last step: a perturbation of ~1e-8
    brings it into view, and plain forward differences see the jump (of order 1e8). With
    the visible sets fixed to the sequence's own, the gradient is the smooth piece's,
    equal to central differences on that piece."""
    scenario = load_scenario("paper-3-box")
    belief = initial_belief(scenario, 0)
    sequence = np.array([[1.0, 0.1], [1.0, -0.2], [1.0, 0.3]])
    reach = LookaheadEngine(scenario.problem, get_objective("trace")).walk(belief.robot_mean, sequence[None])
    distance = float(np.linalg.norm(belief.landmark_means[0] - reach[0, -1, :2]))
    sensor = get_sensor_model("range_bearing", noise_std=[1.5, 0.02], max_range=distance - 1e-12)
    lower, upper = scenario.problem.box
    problem = PlanningProblem(scenario.motion, sensor, scenario.controls, lower, upper)
    engine = LookaheadEngine(problem, get_objective("trace"))
    seen = visible_along(engine, belief, sequence)
    assert not seen[-1, 0], "the landmark must be just out of view"
    value, gradient = value_and_gradient(engine, belief, sequence, lower, upper)
    x, free = sequence.ravel(), [1, 3, 5]  # the turn rates; the box fixes the speed
    plain, smooth = [], []
    for i in free:
        step = RELATIVE_STEP * max(1.0, abs(x[i]))
        ahead = x.copy()
        ahead[i] += step
        plain.append((engine.evaluate_controls(belief, ahead.reshape(1, 3, 2))[0] - value) / step)
        around = np.stack([x, x])
        around[0, i] += 1e-6
        around[1, i] -= 1e-6
        both = engine.evaluate_controls(
            belief, around.reshape(2, 3, 2), np.broadcast_to(seen, (2, *seen.shape))
        )
        smooth.append((both[0] - both[1]) / 2e-6)
    assert max(abs(g) for g in plain) > 1e6, "the case must put a jump within one step"
    np.testing.assert_allclose(gradient.ravel()[free], smooth, rtol=FORWARD_DIFFERENCE_TOLERANCE, atol=1e-9)
    assert gradient[:, 0].tolist() == [0.0, 0.0, 0.0]


@settings(max_examples=20, deadline=None)
@given(
    problem=planning_problems(max_controls=3),
    belief=beliefs(max_landmarks=3),
    steps_left=st.integers(1, 3),
    objective=st.sampled_from(["trace", "logdet"]),
)
def test_never_worse_than_the_discrete_start(problem, belief, steps_left, objective):
    """On any problem with a box (ranged sensors included), the plan stays in the box and
    its objective is at most the discrete optimum it started from."""
    planner = get_planner("continuous", objective=objective)
    result = planner.plan(belief, steps_left, problem)
    start = LookaheadEngine(problem, get_objective(objective)).search(belief, steps_left).objective
    assert problem.in_box(result.sequence)
    assert math.isclose(result.details["discrete_objective"], start, rel_tol=EXACT_TOLERANCE, abs_tol=1e-12)
    assert result.objective <= result.details["discrete_objective"]


def test_without_a_box_the_planner_says_what_to_add():
    scenario = load_scenario("paper-3")
    with pytest.raises(ConfigurationError, match=r"^continuous: the problem has no box of controls"):
        get_planner("continuous").plan(initial_belief(scenario, 0), 3, scenario.problem)


def test_options_are_checked():
    with pytest.raises(ConfigurationError, match="iterations"):
        get_planner("continuous", iterations=0)
    with pytest.raises(ConfigurationError, match="tolerance"):
        get_planner("continuous", tolerance=-1.0)


# --------------------------------------------------------------------------------------
# Closed loop


def test_a_closed_loop_run_applies_controls_of_the_box():
    scenario = load_scenario("paper-7-box")
    run = simulate(scenario, get_planner("continuous"), steps=3, seed=1)
    assert scenario.problem.in_box(run.controls)
    off_grid = run.control_indices == -1
    assert off_grid.any(), "the refinement moves off U here"
    for control, index in zip(run.controls, run.control_indices, strict=True):
        if index >= 0:
            assert control.tolist() == scenario.controls[index].tolist()


def test_a_control_outside_the_box_is_refused():
    class Outside:
        name = "outside"

        def plan(self, belief, steps_left, problem):
            planned = get_planner("continuous").plan(belief, steps_left, problem)
            return type(planned)(problem.upper + 1.0, planned.sequence, None, None, 0, 0.0)

    with pytest.raises(ConfigurationError, match=r"not in the control set U nor in its box"):
        simulate(load_scenario("paper-3-box"), Outside(), steps=1, seed=0)


def test_the_engine_refuses_a_malformed_batch_of_sequences():
    scenario = load_scenario("paper-3")
    engine = LookaheadEngine(scenario.problem, get_objective("trace"))
    for bad in (np.zeros((1, 0, 2)), np.zeros((3, 2)), np.zeros((1, 2, 3))):
        with pytest.raises(ConfigurationError, match=r"sequences must have shape \(B, L >= 1, 2\)"):
            engine.evaluate_controls(initial_belief(scenario, 0), bad)


def test_plan_command_prints_the_controls_and_details(capsys):
    assert main(["plan", "paper-3-box", "--planner", "continuous", "--steps-left", "2"]) == 0
    out = capsys.readouterr().out
    assert "planned controls     [[1.0, " in out
    assert "planned indices" not in out
    assert "discrete objective" in out
    assert "iterations" in out
