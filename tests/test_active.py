"""The ``active`` planner: its goals, its charged objective, its modes and its re-planning,
each against a case worked by hand; its batched scoring against one rollout per path; its
exploring decisions against ``explore``'s."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from activeslam import (
    ConfigurationError,
    get_motion_model,
    get_objective,
    get_planner,
    get_sensor_model,
    load_scenario,
    simulate,
)
from activeslam.belief import Belief
from activeslam.cli import main
from activeslam.geometry import with_virtual_landmarks
from activeslam.lookahead import LookaheadEngine
from activeslam.planning import PlanningProblem
from activeslam.sweepfile import load_sweep
from activeslam_plugins.active import (
    RobotCharged,
    budgeted_steps,
    expected_landmarks,
    revisit_goals,
    single_view_error,
    steered_walk,
    step_lengths,
    steps_to_view,
)
from activeslam_plugins.planners import VirtualGrid
from activeslam_plugins.routes import steer
from tolerances import EXACT_TOLERANCE

TURNS = np.array([[1.0, -0.5], [1.0, 0.0], [1.0, 0.5]])
"""A unicycle's right turn, straight on and left turn at 1 m/s."""


def problem(bounds=((0.0, 0.0), (20.0, 20.0)), **sensor) -> PlanningProblem:
    motion = get_motion_model("unicycle", dt=1.0, noise_std=[0.1, 0.01])
    sensor = {"max_range": 4.0} | sensor
    return PlanningProblem(
        motion, get_sensor_model("range_bearing", **sensor), TURNS, bounds=np.array(bounds), prior_std=2.0
    )


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"path_length": 0}, "path_length must be at least 1"),
        ({"replan_every": 0}, "replan_every must be at least 1"),
        ({"path_length": 4, "replan_every": 5}, r"replan_every must be at most path_length \(4\), got 5"),
        ({"replan_growth": 0.5}, "replan_growth must be at least 1"),
        (
            {"path_length": 30, "max_path_length": 25},
            r"max_path_length must be at least path_length \(30\), got 25",
        ),
        ({"coverage_margin": -1.0}, "coverage_margin must be at least 0"),
        ({"revisit_goals": 2.5}, "revisit_goals must be an integer"),
        ({"robot_charge": "yes"}, "robot_charge must be true or false"),
        ({"lever": -1.0}, "lever must be at least 0"),
        ({"spacing": 0.0}, "spacing must be positive"),
        ({"prior_std": -1.0}, "prior_std must be positive"),
    ],
)
def test_bad_options_are_one_line_errors(options, message):
    with pytest.raises(ConfigurationError, match=message) as caught:
        get_planner("active", **options)
    assert "\n" not in str(caught.value)


def test_revisit_goals_are_the_best_mapped_landmarks_then_the_nearest():
    cov = np.diag([1.0, 1.0, 1.0, 4.0, 4.0, 0.5, 0.25, 1.0, 1.0, 9.0, 9.0])
    mean = np.array([0.0, 0.0, 0.0, 1.0, 1.0, 2.0, 2.0, 3.0, 3.0, -0.5, 0.0])
    belief = Belief(mean, cov, (7, 3, 5, 1))
    # variances 8, 0.75, 2, 18: best (2, 2) then (3, 3); nearest of the others (-0.5, 0), then (1, 1)
    np.testing.assert_array_equal(revisit_goals(belief, 2), [[2.0, 2.0], [3.0, 3.0], [-0.5, 0.0], [1.0, 1.0]])
    np.testing.assert_array_equal(revisit_goals(belief, 1), [[2.0, 2.0], [-0.5, 0.0]])
    assert revisit_goals(Belief.for_robot(np.zeros(3), np.eye(3)), 2).shape == (0, 2)


def test_the_robot_charge_adds_the_pose_variance_with_the_heading_at_the_lever():
    cov = np.diag([1.0, 2.0, 0.01, 5.0, 7.0])
    charged = RobotCharged(get_objective("trace"), charge=3.0, lever=10.0)
    # trace 15.01 + 3 · (1 + 2 + 100 · 0.01) = 27.01
    assert float(charged(cov)) == pytest.approx(27.01, abs=EXACT_TOLERANCE)
    weights = charged.diagonal_weights(5)
    assert weights is not None
    assert float(weights @ np.diag(cov)) == pytest.approx(27.01, abs=EXACT_TOLERANCE)
    assert RobotCharged(get_objective("logdet"), 3.0, 10.0).diagonal_weights(5) is None


def test_the_landmarks_expected_in_the_unseen_ground():
    grid = VirtualGrid(np.zeros((10, 2)))
    grid.unseen[:4] = False  # 4 nodes seen, 6 unseen
    belief = Belief(np.zeros(7), np.eye(7), (0, 1))  # 2 landmarks mapped
    assert expected_landmarks(belief, grid) == pytest.approx(6 * 2 / 4, abs=EXACT_TOLERANCE)


def test_a_steered_path_is_steer_from_each_predicted_pose():
    the_problem = problem()
    pose, goal = np.array([0.0, 0.0, 0.0]), np.array([0.0, 5.0])
    path, poses = steered_walk(the_problem, pose, goal, 4)
    assert len(path) == 4
    for index, reached in zip(path, poses, strict=True):
        assert index == steer(the_problem, pose, goal)
        pose = the_problem.motion.step(pose, TURNS[index])
        np.testing.assert_allclose(reached, pose, rtol=EXACT_TOLERANCE, atol=EXACT_TOLERANCE)


def test_a_goal_comes_into_view_when_the_steered_path_reaches_the_sensors_range():
    the_problem = problem()  # max_range 4 m; straight on at 1 m/s from the origin
    pose, goal = np.array([0.0, 0.0, 0.0]), np.array([10.0, 0.0])
    assert (
        steps_to_view(the_problem, steered_walk(the_problem, pose, goal, 20)[1], goal) == 6
    )  # x = 6: 4 m away
    assert steps_to_view(the_problem, steered_walk(the_problem, pose, goal, 3)[1], goal) == 3  # not within 3
    planner = get_planner("active", path_length=4, max_path_length=20, replan_every=2)
    assert planner.revisit_paths(the_problem, Belief.for_robot(pose, np.eye(3)), goal[None, :], 50).shape == (
        1,
        6,
    )
    assert planner.revisit_paths(the_problem, Belief.for_robot(pose, np.eye(3)), goal[None, :], 5).shape == (
        1,
        5,
    )
    near = np.array([[3.0, 0.0]])  # in view at once: the least length
    assert planner.revisit_paths(the_problem, Belief.for_robot(pose, np.eye(3)), near, 50).shape == (1, 4)


def budgeted(max_distance: float | None, controls=TURNS) -> PlanningProblem:
    """:func:`problem` with a travel budget, and with other controls."""
    base = problem()
    return PlanningProblem(base.motion, base.sensor, controls, bounds=base.bounds, max_distance=max_distance)


def test_the_steps_a_travel_budget_leaves():
    """Every row of TURNS moves the robot 1 m a step (the unicycle moves v·T along its new
    heading: 1 m at 1 m/s, T = 1 s, whatever the turn): 6.5 m left is 7 steps."""
    pose = np.array([3.0, 4.0, 0.7])
    np.testing.assert_allclose(step_lengths(problem(), pose, TURNS), [1.0, 1.0, 1.0], atol=EXACT_TOLERANCE)
    assert budgeted_steps(budgeted(10.0), 50, 3.5, pose) == 7
    assert budgeted_steps(budgeted(10.0), 5, 3.5, pose) == 5  # the steps end first
    assert budgeted_steps(budgeted(10.0), 50, 12.0, pose) == 1  # spent: the run ends at this step
    assert budgeted_steps(budgeted(None), 50, 3.5, pose) == 50  # no budget
    assert budgeted_steps(budgeted(10.0, np.array([[0.0, 0.5]])), 50, 3.5, pose) == 50  # turning on the spot


def test_a_travel_budget_paces_the_run_and_is_spent_by_the_controls_chosen():
    """With 12 m of budget and 100 steps asked for, the run that ``active`` paces is 12
    steps long; three decisions spend what their controls move the robot, noise-free."""
    the_problem = budgeted(12.0)
    planner = get_planner("active")
    pose = np.array([10.0, 10.0, 0.0])
    chosen = [planner.plan(Belief.for_robot(pose, 0.01 * np.eye(3)), 100 - k, the_problem) for k in range(3)]
    run = planner.run_for(the_problem)
    assert run.first_steps_left == 12
    spent = sum(float(step_lengths(the_problem, pose, result.control)[0]) for result in chosen)
    assert run.travelled == pytest.approx(spent, abs=EXACT_TOLERANCE)
    assert run.travelled > 2.9


def test_a_bad_travel_budget_is_one_line():
    with pytest.raises(ConfigurationError, match=r"run\.max_distance must be positive"):
        budgeted(0.0)


def relocalising(planner, the_problem: PlanningProblem, sigma: float = 1.0) -> Belief:
    """After a first (exploring) decision from a confident pose, a belief ``sigma`` [m]
    uncertain with one landmark known to 0.1 m, 49 steps left."""
    planner.plan(Belief.for_robot(np.array([10.0, 10.0, 0.0]), 0.01 * np.eye(3)), 50, the_problem)
    cov = np.diag([sigma**2 / 2, sigma**2 / 2, 0.01, 0.005, 0.005])
    return Belief(np.array([10.0, 10.0, 0.0, 12.0, 10.0]), cov, (0,))


def test_it_follows_the_chosen_path_for_k_steps_then_replans():
    the_problem = problem()
    planner = get_planner("active", path_length=6, replan_every=3, relocalise_above=0.5, coverage_margin=0.0)
    belief = relocalising(planner, the_problem)
    first = planner.plan(belief, 49, the_problem)
    assert first.details["relocalising"]
    assert first.details["replanned"]
    followed = [planner.plan(belief, 49, the_problem) for _ in range(2)]
    assert [r.details["replanned"] for r in followed] == [False, False]
    assert [r.sequence_indices[0] for r in followed] == list(first.sequence_indices[1:3])
    assert followed[0].nodes == 0
    assert planner.plan(belief, 49, the_problem).details["replanned"]


@pytest.mark.parametrize("hold_goal", [True, False])
def test_a_replan_holds_its_goal_until_the_goal_is_in_view(hold_goal):
    """With ``hold_goal`` a re-plan steers at the goal being followed while the sensor does not
    see it from the estimate (the 4 m sensor at (10, 10) heading east: (18, 18) is out of view,
    (13, 10) in it), and chooses among every goal once it does; without, always among every
    goal (the landmark and the start)."""
    the_problem = problem()
    planner = get_planner(
        "active",
        path_length=6,
        replan_every=3,
        relocalise_above=0.5,
        coverage_margin=0.0,
        hold_goal=hold_goal,
    )
    belief = relocalising(planner, the_problem)
    assert planner.plan(belief, 49, the_problem).details["replanned"]
    run = planner.run_for(the_problem)
    every_goal = ["landmark", "start"]

    def replanned_towards(goal: list[float], kind: str) -> dict:
        run.goal, run.kind, run.applied = np.array(goal), kind, planner.replan_every
        details = planner.plan(belief, 48, the_problem).details
        assert details["replanned"]
        return details

    far = replanned_towards([18.0, 18.0], "start")
    assert far["held"] is hold_goal
    assert far["kinds"] == (["start"] if hold_goal else every_goal)
    if hold_goal:
        assert far["goal"] == [18.0, 18.0]
    near = replanned_towards([13.0, 10.0], "landmark")
    assert not near["held"]
    assert near["kinds"] == every_goal


def test_a_rise_of_the_robots_uncertainty_replans_early():
    the_problem = problem()
    planner = get_planner(
        "active", path_length=6, replan_every=6, replan_growth=2.0, relocalise_above=0.5, coverage_margin=0.0
    )
    assert planner.plan(relocalising(planner, the_problem, 1.0), 49, the_problem).details["replanned"]
    steady = relocalising(planner, the_problem, 1.0)
    steady = Belief(steady.mean, steady.cov * 1.9, steady.landmark_ids)
    run = planner.run_for(the_problem)
    run.relocalising, run.plan, run.applied, run.planned_variance = True, (1,) * 6, 1, 1.0
    run.goal = np.array([12.0, 10.0])  # the landmark's
    assert not planner.plan(steady, 48, the_problem).details["replanned"]
    risen = Belief(steady.mean, steady.cov * 2.1 / 1.9, steady.landmark_ids)
    assert planner.plan(risen, 47, the_problem).details["replanned"]


def test_the_chosen_path_is_the_least_of_one_rollout_per_path():
    """Every candidate scored in one batch gives what a rollout of it alone gives, and the
    plan is the least of them (the charge off, so that the objective is the engine's own)."""
    the_problem = problem()
    planner = get_planner(
        "active", path_length=5, replan_every=1, robot_charge=False, relocalise_above=0.5, coverage_margin=0.0
    )
    belief = relocalising(planner, the_problem)
    result = planner.plan(belief, 49, the_problem)
    assert result.details["relocalising"]
    run, _ = planner.begun_run(belief, 49, the_problem)
    goals, _ = planner.goals(belief, run)
    length = planner.revisit_paths(the_problem, belief, goals, 49).shape[1]
    engine = LookaheadEngine(the_problem, planner.objective)
    unseen = run.grid.points[run.grid.unseen]
    values = []
    for goal in goals:
        path = steered_walk(the_problem, belief.robot_mean, goal, length)[0]
        seen = np.zeros(len(unseen), dtype=bool)
        pose = belief.robot_mean
        for index in path:
            pose = the_problem.motion.step(pose, TURNS[index])
            seen |= the_problem.sensor.visible(pose, unseen)
        values.append((path, seen))
    # the batch joins every unseen point some path sees; the others add the same to every path
    joined = np.any([seen for _, seen in values], axis=0)
    virtual = with_virtual_landmarks(belief, unseen[joined], 2.0)
    alone = [engine.evaluate(virtual, path) for path, _ in values]
    assert result.details["objective_with_virtual"] == pytest.approx(min(alone), rel=EXACT_TOLERANCE)
    assert result.objective == pytest.approx(
        engine.evaluate(belief, result.sequence_indices), rel=EXACT_TOLERANCE
    )
    assert result.sequence_indices == values[int(np.argmin(alone))][0]


def test_while_exploring_it_decides_as_explore_does():
    """With a threshold never reached, a run of ``active`` is ``explore``'s, control for
    control, until its grid's second pass (``whole_cells``)."""
    scenario = load_scenario("world-35")
    never = simulate(scenario, get_planner("active", relocalise_above=1e6), steps=40, seed=3)
    explored = simulate(scenario, get_planner("explore"), steps=40, seed=3)
    np.testing.assert_array_equal(never.controls, explored.controls)
    np.testing.assert_array_equal(never.final_belief.cov, explored.final_belief.cov)


def test_relocalising_waits_for_the_time_to_cover_the_rest():
    """4 of 10 nodes covered in the run's first 100 − s steps: the 6 left take 1.5 (100 − s)
    more, and margin 2 wants s > 3 (100 − s), s > 75."""
    planner = get_planner("active", coverage_margin=2.0)
    run, _ = planner.begun_run(Belief.for_robot(np.array([1.0, 1.0, 0.0]), np.eye(3)), 100, problem())
    run.grid = VirtualGrid(np.zeros((10, 2)))
    run.grid.unseen[:4] = False
    assert planner.time_to_relocalise(run, 76)
    assert not planner.time_to_relocalise(run, 75)
    assert not planner.time_to_relocalise(run, 100)  # nothing measured yet
    run.grid.unseen[:] = False
    assert planner.time_to_relocalise(run, 5)  # all covered: always


def test_the_record_of_a_run_belongs_to_one_problem():
    planner = get_planner("active", path_length=3, replan_every=1)
    first = problem()
    planner.plan(Belief.for_robot(np.array([1.0, 1.0, 0.0]), np.eye(3)), 5, first)
    elsewhere = problem(bounds=((500.0, 500.0), (520.0, 520.0)))
    planner.plan(Belief.for_robot(np.array([510.0, 510.0, 0.0]), np.eye(3)), 5, elsewhere)
    run = planner.run_for(elsewhere)
    assert run.grid.points.min() >= 500.0
    np.testing.assert_array_equal(run.start, [510.0, 510.0])


def test_the_command_line_plans_with_active_on_em_40(capsys):
    assert main(["simulate", "em-40", "--planner", "active", "--steps", "12", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["planner"] == "active"
    assert record["steps"] == 12
    assert main(["simulate", "em-40", "--planner", "active", "-o", "path_length=-1"]) == 2
    err = capsys.readouterr().err.strip()
    assert "path_length" in err
    assert len(err.splitlines()) == 1
    assert math.isfinite(record["final_trace"])


def test_the_error_of_a_landmark_seen_once():
    sensor = get_sensor_model("range_bearing", noise_std=[0.3, 0.04])
    assert single_view_error(sensor, 10.0) == pytest.approx(0.5, abs=EXACT_TOLERANCE)  # √(0.09 + 0.16)


def test_relocalising_starts_above_the_threshold_and_ends_at_half_of_it():
    planner = get_planner("active", relocalise_above=1.0)
    the_problem = problem()

    def belief(sigma: float) -> Belief:
        cov = np.diag([sigma**2 / 2, sigma**2 / 2, 0.01, 0.005, 0.005])  # the landmark's error 0.1 m
        return Belief(np.array([10.0, 10.0, 0.0, 12.0, 10.0]), cov, (0,))

    run, grid = planner.begun_run(belief(0.5), 100, the_problem)
    grid.unseen[:] = False  # all covered: time to relocalise
    assert not planner.update_mode(belief(0.9), the_problem, run, 90)
    assert planner.update_mode(belief(1.1), the_problem, run, 89)
    assert run.relocalising
    assert planner.goals(belief(1.1), run)[1] == ["landmark", "start"]
    assert not planner.update_mode(belief(0.6), the_problem, run, 88)
    assert planner.update_mode(belief(0.45), the_problem, run, 87)
    assert not run.relocalising


@pytest.mark.parametrize("cover_between", [True, False])
def test_relocalising_again_waits_for_new_ground(cover_between):
    """Relocalised with 6 of 10 nodes unseen, a robot whose error rises again above the
    threshold relocalises again, with ``cover_between``, only once exploring has seen a node."""
    planner = get_planner("active", relocalise_above=1.0, coverage_margin=0.0, cover_between=cover_between)
    the_problem = problem()

    def belief(sigma: float) -> Belief:
        cov = np.diag([sigma**2 / 2, sigma**2 / 2, 0.01, 0.005, 0.005])  # the landmark's error 0.1 m
        return Belief(np.array([10.0, 10.0, 0.0, 12.0, 10.0]), cov, (0,))

    run, _ = planner.begun_run(belief(0.5), 100, the_problem)
    run.grid = VirtualGrid(np.zeros((10, 2)))
    run.grid.unseen[:4] = False
    assert planner.update_mode(belief(1.1), the_problem, run, 90)  # the first: at once
    assert not planner.update_mode(belief(0.6), the_problem, run, 89)
    assert planner.update_mode(belief(0.4), the_problem, run, 89)  # below half the threshold
    assert run.unseen_when_stopped == 6
    assert planner.update_mode(belief(1.1), the_problem, run, 88) is not cover_between
    run.grid.unseen[4] = False  # exploring saw a node
    assert run.relocalising or planner.update_mode(belief(1.1), the_problem, run, 87)
    assert run.relocalising


def test_once_every_node_is_seen_relocalising_waits_for_nothing():
    """A relocalising that ended with the whole grid seen leaves no new ground to wait for."""
    planner = get_planner("active", relocalise_above=1.0, coverage_margin=0.0)
    the_problem = problem()
    high = Belief.for_robot(np.array([10.0, 10.0, 0.0]), np.diag([0.605, 0.605, 0.01]))  # 1.1 m
    run, grid = planner.begun_run(high, 100, the_problem)
    grid.unseen[:] = False
    run.relocalising = True
    planner.stop_relocalising(run, 0.0)
    assert run.unseen_when_stopped == 0
    assert planner.update_mode(high, the_problem, run, 90)
    assert run.relocalising


def test_a_relocalising_ended_for_want_of_time_also_waits_for_new_ground():
    """4 of 10 nodes covered in 10 steps: with 15 steps left the 6 unseen want 2 · 15 = 30 >
    15, so relocalising ends, and it may start again only once exploring has seen a node."""
    planner = get_planner("active", relocalise_above=1.0, coverage_margin=2.0)
    the_problem = problem()
    high = Belief.for_robot(np.array([10.0, 10.0, 0.0]), np.diag([0.605, 0.605, 0.01]))  # 1.1 m
    run, _ = planner.begun_run(high, 25, the_problem)
    run.grid = VirtualGrid(np.zeros((10, 2)))
    run.grid.unseen[:4] = False
    run.relocalising = True
    assert planner.update_mode(high, the_problem, run, 15)
    assert not run.relocalising
    assert run.unseen_when_stopped == 6
    assert not planner.explored_since(run)
    run.grid.unseen[4] = False  # exploring saw a node
    assert planner.explored_since(run)


def test_relocalising_ends_near_the_best_mapped_landmarks_error():
    """A landmark known to 0.5 m: no revisit brings the robot below it, so 1.5 · 0.5 m ends it."""
    planner = get_planner("active", relocalise_above=1.0)
    the_problem = problem()
    cov = np.diag([0.25, 0.25, 0.01, 0.125, 0.125])  # robot √0.5 ≈ 0.71 m, landmark 0.5 m
    belief = Belief(np.array([10.0, 10.0, 0.0, 12.0, 10.0]), cov, (0,))
    run, grid = planner.begun_run(belief, 100, the_problem)
    grid.unseen[:] = False
    run.relocalising = True
    assert planner.update_mode(belief, the_problem, run, 90)
    assert not run.relocalising


def test_the_built_in_active_slam_sweep():
    sweep = load_sweep("active-slam")
    assert len(sweep.runs) == 4 * 5 * 20 * 2
    assert {s.planner for s in sweep.runs} == {"greedy", "hybrid", "lawnmower", "explore", "active"}
    assert {s.seed for s in sweep.runs} == set(range(20))
    assert {(s.scenario, s.steps) for s in sweep.runs} >= {("world-35 [invariant]", 500), ("em-40", 1000)}
    assert (sweep.baseline, sweep.metric) == ("lawnmower", "world_error")


def test_the_built_in_world_35_comparison():
    sweep = load_sweep("active-world-35")
    assert len(sweep.runs) == 3 * 20
    assert {s.planner for s in sweep.runs} == {"lawnmower", "explore", "active"}
    assert {(s.scenario, s.steps) for s in sweep.runs} == {("world-35", 500)}
    assert (sweep.baseline, sweep.metric) == ("lawnmower", "world_error")
