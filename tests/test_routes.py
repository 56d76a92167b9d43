"""The exploration baselines ``waypoints`` and ``lawnmower``: steering, waypoint switching,
the boustrophedon's waypoints, option checks and closed-loop coverage of world-35."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from activeslam import (
    Belief,
    ConfigurationError,
    PlanningProblem,
    get_motion_model,
    get_planner,
    get_sensor_model,
    load_scenario,
    simulate,
)
from activeslam.cli import main
from activeslam_plugins.routes import PATIENCE

TURNS = (-0.5, 0.0, 0.5)
"""Turn rates [rad/s] of the hand-checked ``U``, at 1 m/s for 1 s."""


def problem(max_range=None, bounds=None):
    """A unicycle (dt 1 s) with ``U`` = 1 m/s at each of :data:`TURNS`."""
    return PlanningProblem(
        get_motion_model("unicycle", dt=1.0),
        get_sensor_model("range_bearing", max_range=max_range),
        np.array([[1.0, turn] for turn in TURNS]),
        bounds=bounds,
    )


def at(x, y, heading=0.0, landmarks=()):
    """A belief with the robot at ``(x, y, heading)`` and the given landmark positions."""
    mean = np.array([x, y, heading, *np.ravel(landmarks)])
    return Belief(mean, 0.01 * np.eye(mean.size), tuple(range(len(landmarks))))


@pytest.mark.parametrize(
    ("waypoint", "expected"),
    [
        # from (0, 0, 0) the three controls end at (cos 0.5, −sin 0.5), (1, 0), (cos 0.5, sin 0.5):
        # distances to (0, 5): 5.55, 5.10, 4.60
        ((0.0, 5.0), 2),
        # to (5, −1): 4.16, 4.12, 4.38 (straight on wins, just)
        ((5.0, -1.0), 1),
        # to (3, −3): 3.30, 3.61, 4.08
        ((3.0, -3.0), 0),
        # to (−5, 0): 5.90, 6.00, 5.90: the two turns tie, and their headings are as far
        # from the bearing to the waypoint (2.72 rad either way): the first row wins
        ((-5.0, 0.0), 0),
    ],
)
def test_steering_picks_the_control_whose_predicted_position_is_closest(waypoint, expected):
    result = get_planner("waypoints", waypoints=[waypoint], reach=0.1).plan(at(0.0, 0.0), 10, problem())
    ends = np.array([[math.cos(turn), math.sin(turn)] for turn in TURNS])
    distances = np.linalg.norm(ends - np.array(waypoint), axis=1)
    assert int(np.argmin(distances)) == expected  # the hand computation above
    assert result.sequence_indices == (expected,)
    assert result.objective is None
    assert result.nodes == 0
    assert dict(result.details) == {"waypoint": 0}


@pytest.mark.parametrize(("waypoint", "expected"), [((5.0, 5.0), 2), ((5.0, 0.0), 1), ((5.0, -5.0), 0)])
def test_where_every_control_ends_at_one_point_the_heading_steers(waypoint, expected):
    """odometry turns after it moves: each control of U ends at (1, 0), heading −0.4, 0 or
    0.4; the bearing from there to (5, 5) is atan2(5, 4) = 0.90, to (5, −5) −0.90."""
    odometry = PlanningProblem(
        get_motion_model("odometry"),
        get_sensor_model("range_bearing"),
        np.array([[1.0, 0.0, -0.4], [1.0, 0.0, 0.0], [1.0, 0.0, 0.4]]),
    )
    result = get_planner("waypoints", waypoints=[waypoint]).plan(at(0.0, 0.0), 1, odometry)
    assert result.sequence_indices == (expected,)


def test_the_next_waypoint_is_taken_within_reach_and_the_route_loops():
    planner = get_planner("waypoints", waypoints=[[10.0, 0.0], [10.0, 10.0]], reach=2.0)
    run = problem()  # the route's progress belongs to one problem object: one run
    assert planner.plan(at(0.0, 0.0), 5, run).details["waypoint"] == 0
    assert planner.plan(at(8.5, 0.5), 4, run).details["waypoint"] == 1
    assert planner.plan(at(9.0, 5.0), 3, run).details["waypoint"] == 1
    assert planner.plan(at(10.0, 9.0), 2, run).details["waypoint"] == 0


def test_without_loop_the_last_waypoint_is_kept():
    planner = get_planner("waypoints", waypoints=[[10.0, 0.0], [10.0, 10.0]], reach=2.0, loop=False)
    run = problem()
    planner.plan(at(9.0, 0.0), 3, run)
    result = planner.plan(at(10.0, 9.5), 2, run)
    assert result.details["waypoint"] == 1
    # still steering at the last waypoint, (10, 10), to the left of the robot heading along +x
    assert result.sequence_indices == (2,)


def test_every_waypoint_within_reach_is_skipped_in_one_decision():
    planner = get_planner("waypoints", waypoints=[[1.0, 0.0], [2.0, 0.0], [3.0, 0.0], [20.0, 0.0]], reach=5.0)
    assert planner.plan(at(0.0, 0.0), 1, problem()).details["waypoint"] == 3


@pytest.mark.parametrize(("loop", "expected"), [(True, 0), (False, 1)])
def test_a_route_all_within_reach_takes_one_pass_at_most(loop, expected):
    planner = get_planner("waypoints", waypoints=[[1.0, 0.0], [0.0, 1.0]], reach=5.0, loop=loop)
    assert planner.plan(at(0.0, 0.0), 1, problem()).details["waypoint"] == expected


@pytest.mark.parametrize(("max_range", "expected"), [(8.0, 1), (None, 0)])
def test_the_default_reach_is_half_the_range_or_one_metre(max_range, expected):
    planner = get_planner("waypoints", waypoints=[[3.9, 0.0], [30.0, 0.0]])
    assert planner.plan(at(2.5, 0.0), 1, problem(max_range)).details["waypoint"] == expected


BOUNDS = [[0.0, 0.0], [100.0, 50.0]]


@pytest.mark.parametrize(
    ("spacing", "start", "expected"),
    [
        # 50 m high, 20 m apart: lanes at 10, 30 and 50 (on the edge, inside), from (0, 0)
        (20.0, (3.0, 2.0), [[0, 10], [100, 10], [100, 30], [0, 30], [0, 50], [100, 50]]),
        # from the corner (100, 50): the same lanes mirrored, 10 m below the top first
        (20.0, (95.0, 48.0), [[100, 40], [0, 40], [0, 20], [100, 20], [100, 0], [0, 0]]),
        # from (100, 0) and from (0, 50)
        (40.0, (80.0, 10.0), [[100, 20], [0, 20]]),
        (40.0, (10.0, 40.0), [[0, 30], [100, 30]]),
        # no lane fits 100 m from the edge: one, at the middle
        (200.0, (3.0, 2.0), [[0, 25], [100, 25]]),
    ],
)
def test_lawnmower_lanes_over_given_bounds(spacing, start, expected):
    planner = get_planner("lawnmower", spacing=spacing)
    assert planner.route(at(*start), problem(bounds=BOUNDS)).tolist() == expected
    planner.plan(at(*start), 1, problem(bounds=BOUNDS))
    assert planner.current_run.route.tolist() == expected  # the route the planner follows


def test_lawnmower_defaults_to_the_range_as_spacing_and_the_default_bounds():
    """Landmark (10, 10), robot (0, 0), range 5: bounds [[−5, −5], [15, 15]], 4 lanes 5 m apart."""
    planner = get_planner("lawnmower")
    result = planner.plan(at(0.0, 0.0, landmarks=[(10.0, 10.0)]), 1, problem(max_range=5.0))
    ys = [-2.5, 2.5, 7.5, 12.5]
    expected = [[x, y] for lane, y in enumerate(ys) for x in ((-5, 15) if lane % 2 == 0 else (15, -5))]
    assert planner.current_run.route.tolist() == expected
    # the first waypoint (−5, −2.5) is 5.6 m away, beyond the reach of 2.5 m: steer to it
    assert result.details["waypoint"] == 0
    assert result.sequence_indices == (0,)  # it lies behind and to the right


def test_lawnmower_lays_its_lanes_once_per_run():
    planner, run = get_planner("lawnmower", spacing=20.0), problem(bounds=BOUNDS)
    planner.plan(at(3.0, 2.0), 2, run)
    lanes = planner.current_run.route.copy()
    planner.plan(at(95.0, 48.0), 1, run)
    assert np.array_equal(planner.current_run.route, lanes)
    planner.plan(at(95.0, 48.0), 1, problem(bounds=BOUNDS))  # another run: laid anew, from its corner
    assert planner.current_run.route[0].tolist() != lanes[0].tolist()


def test_a_waypoint_the_robot_comes_no_nearer_to_is_passed_over():
    # U turns on a 1 m circle only: (10, 0) stays out of reach, and after PATIENCE
    # decisions that bring it no nearer the planner takes the next waypoint
    motion = get_motion_model("unicycle", dt=1.0)
    circling = PlanningProblem(motion, get_sensor_model("range_bearing"), np.array([[1.0, 1.0]]))
    planner, pose = get_planner("waypoints", waypoints=[[10.0, 0.0], [0.0, 10.0]], reach=1.0), np.zeros(3)
    chosen = []
    for _ in range(3 * PATIENCE):
        chosen.append(planner.plan(at(*pose), 100, circling).details["waypoint"])
        pose = motion.step(pose, circling.controls[0])
    assert chosen[0] == 0
    assert 1 in chosen
    assert chosen.index(1) > PATIENCE


def test_simulate_keeps_the_route_state_within_one_run():
    scenario = load_scenario("world-35")
    planner = get_planner("lawnmower")
    first = simulate(scenario, planner, steps=40, seed=0).control_indices.tolist()
    assert simulate(scenario, planner, steps=40, seed=0).control_indices.tolist() == first


@pytest.mark.parametrize(
    ("name", "options", "message"),
    [
        ("waypoints", {"waypoints": "north"}, "waypoints must be an array of numbers"),
        ("waypoints", {"waypoints": [[1.0, 2.0, 3.0]]}, r"waypoints must have shape \(any, 2\)"),
        ("waypoints", {"waypoints": [[1.0, math.nan]]}, "waypoints must be finite"),
        ("waypoints", {"waypoints": np.empty((0, 2))}, "waypoints must hold at least one"),
        ("waypoints", {"waypoints": [[0, 0]], "reach": 0.0}, "reach must be positive"),
        ("waypoints", {"waypoints": [[0, 0]], "reach": "far"}, "reach must be a number"),
        ("waypoints", {"waypoints": [[0, 0]], "loop": 1}, "loop must be true or false"),
        ("lawnmower", {"spacing": -3.0}, "spacing must be positive"),
        ("lawnmower", {"reach": -1.0}, "reach must be positive"),
        ("lawnmower", {"loop": "yes"}, "loop must be true or false"),
    ],
)
def test_bad_options_are_one_line_errors(name, options, message):
    with pytest.raises(ConfigurationError, match=f"planner '{name}': {message}") as caught:
        get_planner(name, **options)
    assert "\n" not in str(caught.value)


def test_lawnmower_maps_more_of_world_35_than_circular():
    """300 of world-35's 500 steps, seed 0: the lanes pass within range of nearly every
    landmark (all 35 at 300 steps, when circular has 6)."""
    scenario = load_scenario("world-35")
    lawnmower = simulate(scenario, get_planner("lawnmower"), steps=300, seed=0)
    circular = simulate(scenario, get_planner("circular"), steps=300, seed=0)
    assert lawnmower.mapped > circular.mapped
    assert lawnmower.mapped >= 0.9 * lawnmower.num_landmarks


def test_simulate_lawnmower_on_the_command_line(capsys):
    assert main(["simulate", "world-35", "--planner", "lawnmower", "--steps", "50", "--json"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert record["landmarks"] == 35
    assert record["mapped"] >= 1


def test_waypoints_from_the_command_line_and_in_the_listing(capsys):
    route = ["--planner", "waypoints", "-o", "waypoints=[[50.0, 50.0]]"]
    assert main(["simulate", "world-35", *route, "--steps", "5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["steps"] == 5
    assert main(["plugins", "--json"]) == 0
    planners = {e["name"]: e for e in json.loads(capsys.readouterr().out) if e["kind"] == "planner"}
    assert {"waypoints", "lawnmower"} <= set(planners)
    options = {o["name"]: o for o in planners["waypoints"]["options"]}
    assert not options["waypoints"]["required"]  # unset: the scenario's [route]
    assert not options["reach"]["required"]


def test_waypoints_without_a_route_is_a_one_line_error():
    """Neither waypoints of its own nor a scenario's [route]: refused when the problem is
    checked (a sweep file's reader) and when it plans, naming the planner's option."""
    planner, bare = get_planner("waypoints"), problem()
    for refuse in (lambda: planner.check_problem(bare), lambda: planner.plan(at(0.0, 0.0), 1, bare)):
        with pytest.raises(ConfigurationError, match="waypoints: give the planner waypoints") as caught:
            refuse()
        assert "\n" not in str(caught.value)
