"""The ``explore`` planner and the virtual map it plans over: each piece against a case
worked by hand, ``virtual = "none"`` against ``hybrid`` decision for decision, and the
pruning of virtual landmarks against the search over all of them."""

from __future__ import annotations

import dataclasses
import itertools
import json
import math

import numpy as np
import pytest

from activeslam import (
    ConfigurationError,
    get_motion_model,
    get_planner,
    get_sensor_model,
    load_scenario,
    simulate,
)
from activeslam.belief import Belief
from activeslam.cli import main
from activeslam.errors import SearchTooLargeError
from activeslam.geometry import default_bounds, grid_points, with_virtual_landmarks
from activeslam.lookahead import LookaheadEngine
from activeslam.observers import OnStep
from activeslam.planning import PlanningProblem
from activeslam.simulate import initial_belief
from activeslam.sweepfile import load_sweep
from activeslam_plugins.planners import VirtualGrid
from activeslam_plugins.routes import PATIENCE
from tolerances import EXACT_TOLERANCE

TOLERANCE = 1e-12
"""The hand-worked cases are exact up to rounding."""

TURNS = np.array([[1.0, -0.5], [1.0, 0.0], [1.0, 0.5]])
"""A unicycle's right turn, straight on and left turn at 1 m/s."""


def unicycle_problem(bounds=None, **sensor) -> PlanningProblem:
    motion = get_motion_model("unicycle", dt=1.0, noise_std=[0.1, 0.01])
    return PlanningProblem(motion, get_sensor_model("range_bearing", **sensor), TURNS, bounds=bounds)


def test_grid_points_reach_both_edges_at_most_a_spacing_apart():
    # x: 10 m in 3 gaps of 10/3 (4 m would need 2.5 gaps); y: 4 m in 1 gap
    third = 10.0 / 3.0
    expected = [[0.0, 0.0], [third, 0.0], [2 * third, 0.0], [10.0, 0.0], [0.0, 4.0], [third, 4.0]]
    expected += [[2 * third, 4.0], [10.0, 4.0]]
    assert np.allclose(
        grid_points(np.array([[0.0, 0.0], [10.0, 4.0]]), 4.0), expected, rtol=0, atol=TOLERANCE
    )
    # a side that is a whole number of spacings gets no extra gap; a short one, its two ends
    assert grid_points(np.array([[0.0, 0.0], [2.0, 2.0]]), 1.0).shape == (9, 2)
    assert grid_points(np.array([[0.0, 0.0], [1.0, 1.0]]), 5.0).tolist() == [
        [0.0, 0.0],
        [1.0, 0.0],
        [0.0, 1.0],
        [1.0, 1.0],
    ]


def test_virtual_landmarks_join_uncorrelated_with_the_prior_and_ids_below_every_real_one():
    belief = Belief(np.array([0.0, 0.0, 0.0, 8.0, 9.0]), np.diag([1.0, 2.0, 3.0, 4.0, 5.0]), (-5,))
    expecting = with_virtual_landmarks(belief, np.array([[1.0, 2.0], [3.0, 4.0]]), 3.0)
    assert expecting.landmark_ids == (-5, -6, -7)
    assert expecting.mean.tolist() == [0.0, 0.0, 0.0, 8.0, 9.0, 1.0, 2.0, 3.0, 4.0]
    expected = np.diag([1.0, 2.0, 3.0, 4.0, 5.0, 9.0, 9.0, 9.0, 9.0])
    assert np.array_equal(expecting.cov, expected)
    assert with_virtual_landmarks(belief, np.empty((0, 2)), 3.0) is belief
    assert with_virtual_landmarks(
        Belief.for_robot(np.zeros(3), np.eye(3)), [[1.0, 1.0]], 1.0
    ).landmark_ids == (-1,)


def test_the_points_seen_in_the_tree_are_those_some_rollout_sees():
    problem = unicycle_problem(max_range=3.0, field_of_view=math.pi / 2)
    engine = LookaheadEngine(problem, get_planner("hybrid").objective)
    belief = Belief.for_robot(np.array([1.0, 2.0, 0.3]), 0.01 * np.eye(3))
    points = grid_points(np.array([[-4.0, -3.0], [8.0, 9.0]]), 1.5)
    expected = np.zeros(len(points), dtype=bool)
    for sequence in itertools.product(range(3), repeat=2):
        for pose, _ in engine.rollout(belief, sequence):
            expected |= problem.sensor.visible(pose, points)
    assert 0 < expected.sum() < len(points)
    seen = np.zeros(len(points), dtype=bool)
    for level in engine.tree(belief.robot_mean, 2):
        seen |= engine.visible(level, points, from_any=True)
    assert np.array_equal(seen, expected)
    assert engine.visible(belief.robot_mean[None], np.empty((0, 2)), from_any=True).shape == (0,)


def test_a_search_too_large_is_refused_before_the_tree_is_walked():
    problem = load_scenario("world-35").problem
    with pytest.raises(SearchTooLargeError, match=r"5\^11 control sequences"):
        get_planner("explore", horizon=11).plan(initial_belief(load_scenario("world-35")), 50, problem)


def test_seeing_a_virtual_landmark_counts_as_information():
    # four grid points, the corners of a 0.2 m box around (5, 5); from (0, 0) heading 0 a
    # 6.5 m, 60° sensor sees them only after the left turn (21° off the heading at 6.1 to
    # 6.4 m; straight on: over 50° off). With the robot alone every control predicts the
    # same trace, so hybrid takes the first.
    problem = unicycle_problem(np.array([[4.9, 4.9], [5.1, 5.1]]), max_range=6.5, field_of_view=math.pi / 3)
    belief = Belief.for_robot(np.zeros(3), 0.01 * np.eye(3))
    hybrid = get_planner("hybrid", horizon=1).plan(belief, 10, problem)
    explore = get_planner("explore", horizon=1, spacing=10.0).plan(belief, 10, problem)
    assert hybrid.sequence_indices == (0,)
    assert explore.sequence_indices == (2,)
    assert explore.details["virtual_landmarks"] == 4
    assert explore.details["frontier"] is False
    # the reported objective is the real belief's, the searched one adds the point's prior
    engine = LookaheadEngine(problem, get_planner("hybrid").objective)
    assert explore.objective == pytest.approx(engine.evaluate(belief, (2,)), rel=EXACT_TOLERANCE)
    assert explore.details["objective_with_virtual"] > explore.objective


def test_where_the_search_sees_no_unseen_point_it_heads_for_the_nearest_and_keeps_it():
    # points at x = 0, 10, 20, 30 and y = 4, 6; the robot at (0, 5) sees the two at x = 0
    # with its 2 m sensor, and after three 1 m steps it reaches 5 m: nothing unseen in
    # view, so it heads for the nearest, (10, 4) (the first of two at equal distance)
    problem = unicycle_problem(np.array([[0.0, 4.0], [30.0, 6.0]]), max_range=2.0)
    planner = get_planner("explore", spacing=10.0)
    result = planner.plan(Belief.for_robot(np.array([0.0, 5.0, 0.0]), 0.01 * np.eye(3)), 50, problem)
    assert result.details["frontier"] is True
    assert result.details["target"] == [10.0, 4.0]
    assert result.sequence_indices == (1,)  # straight on ends nearest
    assert result.nodes == 1
    # nearer to (20, 4) now, but (10, 4) is still unseen: it stays the target
    assert planner.frontier_target(np.array([19.0, 5.0, 0.0]), planner.run_for(problem)).tolist() == [
        10.0,
        4.0,
    ]
    planner.virtual_landmarks(
        Belief.for_robot(np.array([10.0, 5.0, 0.0]), np.eye(3)), planner.run_for(problem)
    )
    assert planner.frontier_target(np.array([10.0, 5.0, 0.0]), planner.run_for(problem)).tolist() == [
        20.0,
        4.0,
    ]
    planner = get_planner("explore", spacing=10.0, frontier=False)
    kept = planner.plan(Belief.for_robot(np.array([0.0, 5.0, 0.0]), 0.01 * np.eye(3)), 50, problem)
    assert kept.details["frontier"] is False


def test_giving_up_the_last_unseen_point_leaves_the_search_to_decide():
    """The target circled for longer than routes.PATIENCE decisions without coming nearer is
    given up; when it was the last unseen point, the decision is the search's (no crash)."""
    problem = unicycle_problem(np.array([[0.0, 4.0], [30.0, 6.0]]), max_range=2.0)
    planner = get_planner("explore", spacing=10.0)
    belief = Belief.for_robot(np.array([0.0, 5.0, 0.0]), 0.01 * np.eye(3))
    planner.plan(belief, 50, problem)
    run = planner.run_for(problem)
    run.grid.unseen[:] = False
    run.grid.unseen[run.target] = True  # the target is all that is left unseen
    pose = np.array([5.0, 5.0, 0.0])
    for _ in range(PATIENCE + 1):
        assert planner.frontier_target(pose, run) is not None
    assert planner.frontier_target(pose, run) is None
    assert not run.grid.unseen.any()
    assert planner.plan(Belief.for_robot(pose, 0.01 * np.eye(3)), 40, problem).details["frontier"] is False


def test_with_whole_cells_a_node_counts_as_seen_only_from_within_its_cells_reach():
    """``whole_cells``: a node in view beyond ``max_range − spacing/√2`` stays unseen, so
    the robot comes near enough for every point of its cell to be in range."""
    problem = unicycle_problem(max_range=4.0)
    belief = Belief.for_robot(np.zeros(3), 0.01 * np.eye(3))
    plain = VirtualGrid.over(problem, belief, 2.0)
    whole = VirtualGrid.over(problem, belief, 2.0, whole_cells=True)
    assert plain.reach == math.inf
    assert whole.reach == pytest.approx(4.0 - 2.0 / math.sqrt(2), abs=EXACT_TOLERANCE)
    distance = np.hypot(*plain.points.T)
    in_view = problem.sensor.visible(np.zeros(3), plain.points) | (distance == 0.0)  # or at it
    near = distance <= whole.reach
    assert (in_view & ~near).any()  # some nodes in view from afar
    plain.mark_seen(np.zeros(3), problem.sensor)
    whole.mark_seen(np.zeros(3), problem.sensor)
    np.testing.assert_array_equal(plain.unseen, ~in_view)
    np.testing.assert_array_equal(whole.unseen, ~(in_view & near))
    planner = get_planner("explore", whole_cells=True, spacing=2.0)
    planner.virtual_landmarks(belief, planner.run_for(problem))
    assert planner.run_for(problem).grid.reach == whole.reach


def test_without_bounds_the_grid_covers_the_default_bounds():
    problem = unicycle_problem(max_range=4.0)
    belief = Belief(np.array([0.0, 0.0, 0.0, 6.0, 2.0]), 0.1 * np.eye(5), (0,))
    planner = get_planner("explore")
    unseen = planner.virtual_landmarks(belief, planner.run_for(problem))
    bounds = default_bounds(belief.landmark_means, belief.robot_mean, problem.sensor)
    grid = grid_points(bounds, 2.0)  # half the 4 m range
    assert np.array_equal(planner.run_for(problem).grid.points, grid)
    assert 0 < len(unseen) < len(grid)


@pytest.mark.parametrize(("world", "steps"), [("world-35", 120), ("random-20m", 60), ("paper-7", 30)])
def test_without_virtual_landmarks_explore_is_hybrid_decision_for_decision(world, steps):
    scenario = load_scenario(world)
    hybrid = simulate(scenario, get_planner("hybrid", horizon=3), steps=steps, seed=2)
    explore = simulate(scenario, get_planner("explore", horizon=3, virtual="none"), steps=steps, seed=2)
    assert np.array_equal(explore.control_indices, hybrid.control_indices)
    assert np.array_equal(explore.nodes, hybrid.nodes)
    assert np.array_equal(explore.trace, hybrid.trace)
    belief, problem = initial_belief(scenario, 2), scenario.problem
    first = get_planner("hybrid", horizon=3).plan(belief, steps, problem)
    same = get_planner("explore", horizon=3, virtual="none").plan(belief, steps, problem)
    assert (same.sequence_indices, same.objective, same.nodes) == (
        first.sequence_indices,
        first.objective,
        first.nodes,
    )


@pytest.mark.parametrize(
    ("world", "steps"), [("world-35", 120), pytest.param("grid-100", 60, marks=pytest.mark.long)]
)
def test_leaving_out_the_virtual_landmarks_out_of_view_changes_no_decision(world, steps):
    """Replays a run's beliefs: explore's sequence is optimal over every unseen point too
    (checked at every third decision: a search over every unseen point is slow)."""
    scenario = load_scenario(world)
    beliefs: list[Belief] = []
    simulate(
        scenario,
        get_planner("explore"),
        steps=steps,
        seed=0,
        observers=[OnStep(lambda k, b: beliefs.append(b))],
    )
    planner, problem = get_planner("explore"), scenario.problem
    engine = LookaheadEngine(problem, planner.objective)
    searched = 0
    for k, belief in enumerate(beliefs[:-1]):
        result = planner.plan(belief, steps - k, problem)
        if result.details["frontier"] or k % 3:
            continue
        everything = with_virtual_landmarks(
            belief,
            planner.run_for(problem).grid.points[planner.run_for(problem).grid.unseen],
            planner.prior_for(problem),
        )
        best = engine.search(everything, planner.horizon_for(steps - k))
        chosen = engine.evaluate(everything, result.sequence_indices)
        assert chosen <= best.objective * (1 + EXACT_TOLERANCE), k
        searched += result.details["virtual_landmarks"] > 0
    assert searched > 5  # the check saw decisions with virtual landmarks in the search


def test_explore_maps_more_of_world_35_than_hybrid():
    scenario = load_scenario("world-35")
    hybrid = simulate(scenario, get_planner("hybrid"), steps=150, seed=0)
    explore = simulate(scenario, get_planner("explore"), steps=150, seed=0)
    assert explore.mapped > hybrid.mapped
    assert explore.final_world_uncertainty < hybrid.final_world_uncertainty


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"virtual": "dense"}, "virtual must be one of grid, none, got 'dense'"),
        ({"spacing": -1.0}, "spacing"),
        ({"spacing": 0.0}, "spacing"),
        ({"prior_std": 0.0}, "prior_std"),
        ({"prior_std": -2.0}, "prior_std"),
        ({"frontier": "yes"}, "frontier must be true or false"),
        ({"horizon": 0}, "horizon"),
    ],
)
def test_bad_options_are_one_line_errors(options, message):
    with pytest.raises(ConfigurationError, match=message) as caught:
        get_planner("explore", **options)
    assert "\n" not in str(caught.value)


def test_the_command_line_plans_with_explore(capsys):
    assert main(["simulate", "world-35", "--planner", "explore", "--steps", "20", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["planner"] == "explore"
    assert record["mapped"] >= 1
    assert main(["simulate", "world-35", "--planner", "explore", "-o", "prior_std=-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "prior_std" in err
    assert len(err.splitlines()) == 1


def test_a_grid_too_fine_for_the_bounds_is_a_one_line_error(capsys):
    problem = load_scenario("world-35").problem
    with pytest.raises(ConfigurationError, match=r"^spacing 1e-06 m lays more than 1,000,000 grid points"):
        get_planner("explore", spacing=1e-6).plan(initial_belief(load_scenario("world-35")), 5, problem)
    assert main(["simulate", "world-35", "--planner", "explore", "-o", "spacing=1e-6", "--steps", "2"]) == 2
    assert len(capsys.readouterr().err.strip().splitlines()) == 1


def test_at_most_max_virtual_landmarks_join_a_search_the_nearest():
    scenario = load_scenario("world-35")
    belief, problem = initial_belief(scenario), scenario.problem
    every = get_planner("explore").plan(belief, 50, problem).details["virtual_landmarks"]
    assert every > 2
    capped = get_planner("explore", max_virtual=2)
    assert capped.plan(belief, 50, problem).details["virtual_landmarks"] == 2


def test_the_virtual_prior_defaults_to_the_problems():
    def searched(prior_std_of_problem, **options):
        problem = unicycle_problem(
            np.array([[4.9, 4.9], [5.1, 5.1]]), max_range=6.5, field_of_view=math.pi / 3
        )
        problem = dataclasses.replace(problem, prior_std=prior_std_of_problem)
        belief = Belief.for_robot(np.zeros(3), 0.01 * np.eye(3))
        return get_planner("explore", horizon=1, **options).plan(belief, 10, problem).details

    assert searched(3.0)["objective_with_virtual"] == searched(10.0, prior_std=3.0)["objective_with_virtual"]
    assert searched(3.0)["objective_with_virtual"] < searched(10.0)["objective_with_virtual"]


def test_the_record_of_seen_ground_belongs_to_one_problem():
    planner = get_planner("explore", spacing=10.0)
    first = unicycle_problem(np.array([[0.0, 0.0], [20.0, 20.0]]), max_range=2.0)
    planner.plan(Belief.for_robot(np.array([0.0, 0.0, 0.0]), np.eye(3)), 5, first)
    assert (
        len(planner.virtual_landmarks(Belief.for_robot(np.zeros(3), np.eye(3)), planner.run_for(first))) == 8
    )
    elsewhere = unicycle_problem(np.array([[500.0, 500.0], [520.0, 520.0]]), max_range=2.0)
    result = planner.plan(Belief.for_robot(np.array([510.0, 510.0, 0.0]), np.eye(3)), 5, elsewhere)
    assert result.details["target"][0] >= 500.0  # laid anew over the new bounds


def test_a_frontier_point_the_robot_cannot_approach_is_given_up():
    # U turns on a 1 m circle only: the robot never gets nearer to (10, 4) than the circle allows
    motion = get_motion_model("unicycle", dt=1.0, noise_std=[0.1, 0.01])
    problem = PlanningProblem(
        motion,
        get_sensor_model("range_bearing", max_range=2.0),
        [[1.0, 1.0]],
        bounds=[[0.0, 4.0], [30.0, 6.0]],
    )
    planner, pose = get_planner("explore", spacing=10.0, horizon=1), np.array([0.0, 5.0, 0.0])
    targets = []
    for _ in range(3 * PATIENCE):
        targets.append(planner.plan(Belief.for_robot(pose, np.eye(3)), 100, problem).details["target"])
        pose = motion.step(pose, problem.controls[0])
    assert targets[0] == [10.0, 4.0]
    assert targets[-1] != [10.0, 4.0]
    assert [10.0, 4.0] not in planner.virtual_landmarks(
        Belief.for_robot(pose, np.eye(3)), planner.run_for(problem)
    ).tolist()


def test_the_built_in_exploration_sweep():
    sweep = load_sweep("exploration")
    assert len(sweep.runs) == 3 * 5 * 20
    assert {s.scenario for s in sweep.runs} == {"world-35", "random-20m", "grid-100"}
    assert {s.planner for s in sweep.runs} == {"circular", "lawnmower", "greedy", "hybrid", "explore"}
    assert {s.steps for s in sweep.runs} == {500}
    assert {s.seed for s in sweep.runs} == set(range(20))
    assert (sweep.baseline, sweep.metric) == ("hybrid", "world_uncertainty")
