"""Bailey and Nieto's worlds: the ``bicycle`` motion model against a hand computation and
his ``predict.m``, his steering controller, the ``[route]`` table, and the scenarios
``bailey-webmap``, ``bailey-densemap`` and ``bailey-linemap`` run with ``waypoints`` (his
run: every waypoint reached in order, along the path of his own noise-free loop) and with
the look-ahead planners."""

from __future__ import annotations

import math
import re
import tomllib
from pathlib import Path

import numpy as np
import pytest

from activeslam import (
    Belief,
    ConfigurationError,
    ScenarioError,
    get_motion_model,
    get_objective,
    get_planner,
    load_scenario,
    simulate,
)
from activeslam.ekf import SlamEKF
from activeslam.lookahead import LookaheadEngine
from activeslam.models import SteeredMotion, wrap_angle
from activeslam.scenario import scenario_from_tables
from tolerances import EXACT_TOLERANCE

BAILEY = ("bailey-webmap", "bailey-densemap", "bailey-linemap")

HIS_PATH_TOLERANCE = 1.5
"""Furthest [m] our noise-free ``waypoints`` run may be from where his loop is at the same
observation: ours steers once per observation interval (nine of his control intervals),
his at every one, which shifts the turns a little along the path (measured: 0, 0.57 and
1.13 m on linemap, densemap and webmap, the last after two passes)."""


def test_a_step_of_two_intervals_by_hand():
    """Two intervals of 0.5 s at 2 m/s, steering π/2, wheelbase 1: the first moves 1 m along
    φ + G = π/2 to (0, 1) and turns by 1·sin(π/2)/1 = 1 rad; the second moves 1 m along
    1 + π/2 to (−sin 1, 1 + cos 1) and turns to 2 rad."""
    bicycle = get_motion_model("bicycle", substeps=2, control_dt=0.5, wheelbase=1.0)
    end = bicycle.step(np.zeros(3), np.array([2.0, math.pi / 2]))
    assert end == pytest.approx([-math.sin(1.0), 1.0 + math.cos(1.0), 2.0], abs=EXACT_TOLERANCE)
    # the noise is [δV₀, δG₀, δV₁, δG₁]: −π/2 on the second interval's steering drives it
    # straight along the heading of 1 rad
    noisy = bicycle.step(np.zeros(3), np.array([2.0, math.pi / 2]), np.array([0.0, 0.0, 0.0, -math.pi / 2]))
    assert noisy == pytest.approx([math.cos(1.0), 1.0 + math.sin(1.0), 1.0], abs=EXACT_TOLERANCE)
    assert bicycle.dt == 1.0
    assert bicycle.noise_dim == 4


def his_predict(mean, cov, speed, steer, noise_cov, wheelbase, dt):
    """His ``predict.m`` for the vehicle alone: one control interval, Jacobians ``Gv``, ``Gu``."""
    s, c = math.sin(steer + mean[2]), math.cos(steer + mean[2])
    vts, vtc = speed * dt * s, speed * dt * c
    gv = np.array([[1.0, 0.0, -vts], [0.0, 1.0, vtc], [0.0, 0.0, 1.0]])
    gu = np.array(
        [
            [dt * c, -vts],
            [dt * s, vtc],
            [dt * math.sin(steer) / wheelbase, speed * dt * math.cos(steer) / wheelbase],
        ]
    )
    turned = mean[2] + speed * dt * math.sin(steer) / wheelbase
    return (
        np.array([mean[0] + vtc, mean[1] + vts, float(wrap_angle(turned))]),
        gv @ cov @ gv.T + gu @ noise_cov @ gu.T,
    )


@pytest.mark.parametrize("steer", [-0.5, 0.0, 0.2, 0.5236])
def test_one_step_predicts_what_his_predict_does_nine_times(steer):
    """The step's F1 P F1ᵀ + F2 Σ F2ᵀ (the filter's and the engine's prediction) is his
    nine interval-by-interval predictions of the pose and its covariance."""
    bicycle = get_motion_model("bicycle")
    pose, control = np.array([3.0, -2.0, 3.1]), np.array([3.0, steer])
    cov = np.array([[0.04, 0.01, 0.002], [0.01, 0.09, -0.003], [0.002, -0.003, 0.0025]])
    f1, f2 = bicycle.jacobians(pose, control)
    mean, his_cov = pose, cov
    for _ in range(bicycle.substeps):
        interval_noise = np.diag(np.asarray(bicycle.noise_std) ** 2)
        mean, his_cov = his_predict(mean, his_cov, 3.0, steer, interval_noise, 4.0, 0.025)
    assert bicycle.step(pose, control) == pytest.approx(mean, abs=EXACT_TOLERANCE)
    assert f1 @ cov @ f1.T + f2 @ bicycle.noise_cov @ f2.T == pytest.approx(his_cov, abs=EXACT_TOLERANCE)


def test_his_steering_controller_by_hand():
    """compute_steering.m: towards pointing the wheels at the target, by at most
    RATEG · dt (20°/s over 0.225 s = 4.5°) per step, never past MAXG (30°)."""
    bicycle = get_motion_model("bicycle")
    assert isinstance(bicycle, SteeredMotion)
    limit = math.radians(20.0) * 0.225
    ahead_left = bicycle.steer_towards(np.zeros(3), np.array([10.0, 10.0]), None)  # wants 45°
    assert ahead_left == pytest.approx([3.0, limit], abs=EXACT_TOLERANCE)
    nearly = bicycle.steer_towards(np.zeros(3), np.array([10.0, 0.1]), np.array([3.0, 0.0]))
    assert nearly[1] == pytest.approx(math.atan2(0.1, 10.0), abs=EXACT_TOLERANCE)  # within the rate
    held = bicycle.steer_towards(np.zeros(3), np.array([-1.0, 0.1]), np.array([3.0, math.radians(29.0)]))
    assert held[1] == pytest.approx(math.radians(30.0), abs=EXACT_TOLERANCE)  # behind: +4.5° clipped
    # the change is wrapped: from 20°, the target at −174° (bearing of (−10, −1)) lies 166°
    # further left, not 194° to the right, so the steering turns left by the rate's 4.5°
    wrapped = bicycle.steer_towards(np.zeros(3), np.array([-10.0, -1.0]), np.array([3.0, math.radians(20.0)]))
    assert wrapped[1] == pytest.approx(math.radians(20.0) + limit, abs=EXACT_TOLERANCE)


def at_start() -> Belief:
    """The robot at the origin, heading along x, nearly certain, no landmark mapped."""
    return Belief.for_robot(np.zeros(3), 1e-4 * np.eye(3))


def with_route(route: str):
    """bailey-linemap with the ``[route]`` table ``route`` (TOML) in place of its own."""
    tables = {**load_scenario("bailey-linemap").document, "route": tomllib.loads(route)}
    return scenario_from_tables(tables, source="world.toml", name="routed")


@pytest.mark.parametrize(
    ("route", "message"),
    [
        ("waypoints = []", r"route.waypoints must have shape \(any, 2\)"),
        ("waypoints = [[1.0, 2.0, 3.0]]", r"route.waypoints must have shape \(any, 2\)"),
        ("waypoints = [[1.0, 2.0]]\nloops = 0", "route.loops must be at least 1"),
        ("waypoints = [[1.0, 2.0]]\nloops = 1.5", "route.loops must be an integer"),
        ("waypoints = [[1.0, 2.0]]\nreach = -1.0", "route.reach must be positive"),
        ("waypoints = [[1.0, 2.0]]\nlaps = 2", "unknown field route.laps"),
        ("loops = 2", "missing field route.waypoints"),
    ],
)
def test_bad_routes_are_one_line_errors(route, message):
    with pytest.raises(ScenarioError, match=message) as caught:
        with_route(route)
    assert str(caught.value).startswith("world.toml: ")
    assert "\n" not in str(caught.value)


def test_a_route_of_no_waypoints_from_python_is_refused():
    tables = dict(load_scenario("bailey-linemap").document)
    tables["route"] = {"waypoints": np.empty((0, 2))}
    with pytest.raises(ScenarioError, match=r"route\.waypoints must hold at least one"):
        scenario_from_tables(tables, source="tables")


def test_the_route_is_what_waypoints_follows_unless_given_its_own():
    scenario = with_route("waypoints = [[30.0, 0.0], [30.0, 30.0]]\nloops = 2\nreach = 1.5")
    route = scenario.problem.route
    assert route is not None
    assert (route.waypoints.tolist(), route.loops, route.reach) == ([[30.0, 0.0], [30.0, 30.0]], 2, 1.5)
    follows = get_planner("waypoints")
    follows.plan(at_start(), 5, scenario.problem)
    assert follows.current_run.route.tolist() == [[30.0, 0.0], [30.0, 30.0]]
    assert (follows.current_run.passes, follows.current_run.reach) == (2, 1.5)
    own = get_planner("waypoints", waypoints=[[-5.0, 0.0]], reach=2.0)
    own.plan(at_start(), 5, scenario.problem)
    assert own.current_run.route.tolist() == [[-5.0, 0.0]]
    assert (own.current_run.passes, own.current_run.reach) == (None, 2.0)


@pytest.mark.parametrize(("loops", "expected"), [("loops = 2", [0, 1, 1, 1]), ("", [0, 0, 0, 0])])
def test_loops_count_the_passes_then_keep_the_last(loops, expected):
    """Every waypoint within reach, and a decision goes at most once over the route: the
    first passes both waypoints and starts the second pass; with two passes the second
    decision ends on the last waypoint, kept from then on; with no count, each decision
    goes round once more and ends on the first."""
    scenario = with_route(f"waypoints = [[10.0, 0.0], [20.0, 0.0]]\nreach = 100.0\n{loops}")
    planner = get_planner("waypoints")
    seen = [planner.plan(at_start(), 1, scenario.problem).details["waypoint"] for _ in expected]
    assert seen == expected


def noise_free(name: str):
    scenario = load_scenario(name)
    tables = dict(scenario.document)
    tables["run"] = {**tables["run"], "truth_noise": False}
    return scenario_from_tables(tables, name=name)


def his_noise_free_path(scenario) -> np.ndarray:
    """His ``ekfslam_sim.m`` main loop without noise: ``compute_steering.m`` from the true
    pose and ``vehicle_model.m`` every DT_CONTROLS, NUMBER_LOOPS passes; the poses at
    his observations (whenever 0.025 s summed since the last reaches DT_OBSERVE)."""
    speed, max_steer, rate, wheelbase, dt = 3.0, math.radians(30.0), math.radians(20.0), 4.0, 0.025
    route = scenario.problem.route
    waypoints, loops = route.waypoints, route.loops
    pose, steer, current, since, poses = np.zeros(3), 0.0, 0, 0.0, [np.zeros(3)]
    while True:
        if np.sum((waypoints[current] - pose[:2]) ** 2) < 1.0:
            current += 1
            if current == len(waypoints):
                loops -= 1
                if loops == 0:
                    return np.array(poses)
                current = 0
        target = waypoints[current]
        change = float(wrap_angle(math.atan2(target[1] - pose[1], target[0] - pose[0]) - pose[2] - steer))
        steer += math.copysign(min(abs(change), rate * dt), change)
        steer = math.copysign(min(abs(steer), max_steer), steer)
        pose = np.array(
            [
                pose[0] + speed * dt * math.cos(steer + pose[2]),
                pose[1] + speed * dt * math.sin(steer + pose[2]),
                float(wrap_angle(pose[2] + speed * dt * math.sin(steer) / wheelbase)),
            ]
        )
        since += dt
        if since >= 0.2:
            since = 0.0
            poses.append(pose)


@pytest.mark.slow
@pytest.mark.parametrize("name", BAILEY)
def test_waypoints_is_his_run(name):
    """Noise-free, ``waypoints`` on the scenario's route reaches every waypoint of every
    pass in order, within the scenario's steps (his run's observations), and keeps within
    :data:`HIS_PATH_TOLERANCE` of his own loop's path at each of his observations."""
    scenario = noise_free(name)
    run = simulate(scenario, get_planner("waypoints"), seed=0)
    truth = np.asarray(run.true_poses)[:, :2]
    route = scenario.problem.route
    assert route is not None
    assert route.loops is not None
    assert route.reach == 1.0
    step = 0
    for waypoint in np.tile(route.waypoints, (route.loops, 1)):
        within = np.flatnonzero(np.linalg.norm(truth[step:] - waypoint, axis=1) <= route.reach)
        assert within.size, f"waypoint {waypoint.tolist()} not reached after step {step}"
        step += int(within[0])
    his = his_noise_free_path(scenario)
    assert len(his) == scenario.steps + 1  # the scenario lasts his run
    assert np.linalg.norm(truth - his[:, :2], axis=1).max() <= HIS_PATH_TOLERANCE


@pytest.mark.parametrize("name", BAILEY)
@pytest.mark.parametrize(
    ("planner", "options"),
    [("waypoints", {}), ("greedy", {}), ("hybrid", {"horizon": 2}), ("explore", {"horizon": 2})],
)
def test_each_world_runs_a_short_simulation(name, planner, options):
    scenario = load_scenario(name)
    run = simulate(scenario, get_planner(planner, **options), seed=1, steps=20)
    assert run.mapped >= 1
    # at his 3 m/s for 20 observation intervals of 0.225 s, give or take the speed noise
    assert run.path_length == pytest.approx(20 * 0.225 * 3.0, rel=0.1)
    if planner == "waypoints":  # his controller: points of the box, no row of U
        assert np.all(np.asarray(run.controls)[:, 0] == 3.0)
        assert np.all(np.abs(np.asarray(run.controls)[:, 1]) <= math.radians(30.0))


@pytest.mark.parametrize("planner", ["waypoints", "lawnmower"])
@pytest.mark.parametrize("motion", [{"speed": 2.0}, {"max_steer": 1.0}])
def test_a_steered_vehicle_needs_its_steering_in_the_box(planner, motion):
    """The controller's speed, or a steering angle it may reach at a sharp turn, outside the
    scenario's box: refused in one line before the first step, not at the turn."""
    tables = dict(load_scenario("bailey-linemap").document)
    tables["motion"] = {**tables["motion"], **motion}
    scenario = scenario_from_tables(tables, name="outside")
    with pytest.raises(
        ConfigurationError, match=rf"^<tables>: {planner}: motion model 'bicycle' steers itself"
    ) as caught:
        simulate(scenario, get_planner(planner), seed=0, steps=3)
    assert "\n" not in str(caught.value)


def documented_numbers() -> list[tuple[str, str]]:
    """``(field, value)`` of each row of docs/bailey.md's table of his numbers."""
    page = (Path(__file__).resolve().parents[1] / "docs" / "bailey.md").read_text("utf-8")
    found = re.search(r"<!-- begin bailey numbers -->\n(.*?)\n<!-- end bailey numbers -->", page, re.S)
    assert found, "docs/bailey.md has no table of his numbers"
    rows = [line.strip("|").split("|") for line in found.group(1).splitlines()[2:]]
    return [(cells[2].strip().strip("`"), cells[3].strip()) for cells in rows]


def documented_value(text: str) -> float:
    """A value as the page writes it: a number, or degrees (``30°``) stored in radians."""
    return math.radians(float(text[:-1])) if text.endswith("°") else float(text)


def field_value(document, field: str) -> float:
    """``table.key`` or ``table.key[i]`` of a scenario's tables."""
    table, key = field.split(".")
    key, _, index = key.partition("[")
    value = document[table][key]
    return float(value[int(index.rstrip("]"))] if index else value)


def test_the_page_lists_every_number_the_scenarios_hold():
    """Each row's field holds its value in every scenario (a row of three values, one per
    scenario in the page's order), and each scenario's route, landmarks and length are
    those the page's first table gives."""
    rows = documented_numbers()
    assert len(rows) >= 15
    documents = [load_scenario(name).document for name in BAILEY]
    for field, text in rows:
        values = [documented_value(part.strip()) for part in text.split(",")]
        for document, value in zip(documents, values * 3 if len(values) == 1 else values, strict=True):
            assert field_value(document, field) == pytest.approx(value, rel=EXACT_TOLERANCE), field
    lines = (Path(__file__).resolve().parents[1] / "docs" / "bailey.md").read_text("utf-8").splitlines()
    for name in BAILEY:
        scenario = load_scenario(name)
        route = scenario.problem.route
        assert route is not None
        line = next(line for line in lines if line.startswith(f"| `{name}` |"))
        cells = [cell.strip() for cell in line.strip("|").split("|")]
        counts = (len(scenario.landmarks), len(route.waypoints), route.loops, scenario.steps)
        assert cells[2:] == [str(count) for count in counts]


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ({"substeps": 0}, "substeps must be at least 1"),
        ({"substeps": 2.5}, "substeps must be an integer"),
        ({"wheelbase": 0.0}, "wheelbase must be at least 0.01"),
        ({"control_dt": -0.025}, "control_dt must be positive"),
        ({"noise_std": [0.3, -0.05]}, "noise_std must be non-negative"),
        ({"max_steer": 2.0}, "max_steer must be at most 1.5708"),
        ({"steer_rate": 0.0}, "steer_rate must be positive"),
        ({"speed": "fast"}, "speed must be a number"),
    ],
)
def test_bad_bicycle_options_are_one_line_errors(options, message):
    with pytest.raises(ConfigurationError, match=f"motion model 'bicycle': {message}") as caught:
        get_motion_model("bicycle", **options)
    assert "\n" not in str(caught.value)


def test_the_engine_predicts_what_the_filter_does_on_a_bailey_world():
    """From a belief of bailey-densemap 30 steps in, three steps of the look-ahead engine
    (either backend) give the covariances of the filter predicting with the bicycle and
    updating with the visible mapped landmarks' noise-free observations (zero innovations,
    Assumption III): the filter and the engine share the model's step and Jacobians."""
    scenario = load_scenario("bailey-densemap")
    belief = simulate(scenario, get_planner("greedy"), seed=0, steps=30).final_belief
    sequence = [4, 0, 2]
    ekf = SlamEKF(belief, scenario.motion, scenario.sensor)
    expected = []
    for index in sequence:
        ekf.predict(scenario.controls[index])
        pose = ekf.belief.robot_mean
        mapped = ekf.belief.landmark_means
        seen = scenario.sensor.visible(pose, mapped)
        assert seen.sum() >= 2  # an update, not the prediction alone
        z = scenario.sensor.observe(pose, mapped[seen])
        ekf.update({i: zi for i, zi in zip(np.asarray(ekf.belief.landmark_ids)[seen], z, strict=True)})
        expected.append(ekf.belief.cov)
    for backend in ("numpy", "numba"):
        rolled = LookaheadEngine(scenario.problem, get_objective("trace"), backend=backend).rollout(
            belief, sequence
        )
        for (_, cov), filtered in zip(rolled, expected, strict=True):
            assert np.abs(cov - filtered).max() <= EXACT_TOLERANCE * np.abs(filtered).max()
