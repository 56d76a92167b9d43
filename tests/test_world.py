"""Whole-world metrics: each against a case worked by hand, and the ``[world]`` setting."""

from __future__ import annotations

import math
import tomllib
from importlib import resources

import numpy as np
import pytest
from scipy.optimize import least_squares

from activeslam import ScenarioError, get_planner, load_scenario, simulate
from activeslam.belief import Belief
from activeslam.geometry import NOMINAL_RANGE
from activeslam.metrics import (
    DEFAULT_PRIOR_STD,
    anchor_floor,
    distance_to_90,
    landmark_nees,
    map_rmse,
    path_length,
    robot_rmse,
    steps_to_90,
    travelled,
    world_error,
    world_uncertainty,
)
from activeslam.scenario import parse_scenario, scenario_from_tables
from helpers import BENCHMARKS, module_from_file
from test_scenario import GOOD
from tolerances import MONTE_CARLO_SHARE

TOLERANCE = 1e-12
"""The hand-worked cases are exact up to rounding."""

TRUTH = np.array([[0.0, 0.0], [10.0, 0.0], [5.0, 5.0]])


def two_mapped() -> Belief:
    """Landmarks 2 and 0 mapped, off by (3, 4) and (0, 0); covariance diagonal."""
    mean = np.array([0.0, 0.0, 0.0, 8.0, 9.0, 0.0, 0.0])
    return Belief(mean, np.diag([1.0, 2.0, 3.0, 9.0, 16.0, 1.0, 1.0]), (2, 0))


def test_world_uncertainty_counts_each_unmapped_landmark_at_the_prior():
    # trace 1+2+3+9+16+1+1 = 33; one of three landmarks unmapped: 2 · 2² = 8
    assert world_uncertainty(two_mapped(), 3, 2.0) == pytest.approx(41.0, abs=TOLERANCE)
    robot_only = Belief.for_robot(np.zeros(3), np.diag([1.0, 1.0, 1.0]))
    assert world_uncertainty(robot_only, 4, 0.5) == pytest.approx(3.0 + 4 * 2 * 0.25, abs=TOLERANCE)


def test_world_error_counts_each_mapped_error_and_each_unmapped_landmark_at_the_prior():
    # errors (3, 4) and (0, 0): 25 + 0; landmark 1 unmapped: 2 · 2² = 8
    assert world_error(two_mapped(), TRUTH, 2.0) == pytest.approx(33.0, abs=TOLERANCE)
    robot_only = Belief.for_robot(np.zeros(3), np.eye(3))
    assert world_error(robot_only, TRUTH, 0.5) == pytest.approx(3 * 2 * 0.25, abs=TOLERANCE)


def test_world_error_matches_world_uncertainty_in_expectation_for_a_consistent_map():
    """Estimates drawn from the belief's own covariance around the truth: the mean of the
    squared errors is the trace of the landmark block, so the two metrics agree on average."""
    rng = np.random.default_rng(7)
    belief = two_mapped()
    block = belief.cov[3:, 3:]
    truth = TRUTH.copy()
    draws = 20_000
    errors = rng.multivariate_normal(np.zeros(4), block, size=draws)
    total = 0.0
    for error in errors:
        mean = belief.mean.copy()
        mean[3:] = truth[[2, 0]].ravel() + error
        total += world_error(Belief(mean, belief.cov, belief.landmark_ids), truth, 2.0)
    landmark_part = world_uncertainty(belief, 3, 2.0) - float(np.trace(belief.cov[:3, :3]))
    # the mean of 20 000 draws of a sum of squares with variance 2·Σλ² is within 5 standard errors
    spread = math.sqrt(2 * float(np.sum(np.linalg.eigvalsh(block) ** 2)) / draws)
    assert abs(total / draws - landmark_part) < 5 * spread


def test_the_anchor_floor_is_the_error_of_an_oracle_told_the_relative_map():
    """Monte Carlo of the oracle the floor bounds: the map and the first pose known relative
    to each other, the first motion's noise estimated (least squares with its prior) from
    the landmarks seen at the exact start. Its mean squared map error is the floor."""
    scenario = load_scenario("world-35")
    motion, sensor = scenario.problem.motion, scenario.problem.sensor
    pose = np.array([0.0, 0.0, 0.3])
    truth = np.array([[8.0, 3.0], [12.0, -4.0], [15.0, 9.0], [-30.0, 5.0], [60.0, 40.0]])  # 3 in view
    control = np.array([3.0, 0.25])
    assert np.asarray(sensor.visible(pose, truth)).sum() == 3
    first = motion.step(pose, control)

    def moved(noise):
        """The map carried rigidly with the first pose that ``noise`` makes."""
        reached = motion.step(pose, control, noise)
        turn = reached[2] - first[2]
        rotation = np.array([[np.cos(turn), -np.sin(turn)], [np.sin(turn), np.cos(turn)]])
        return reached[:2] + (truth - first[:2]) @ rotation.T

    noise_root = np.linalg.cholesky(motion.noise_cov)
    sensor_root = np.linalg.cholesky(sensor.noise_cov)

    def residuals(d, z):
        """Whitened prior and measurement residuals of the noise ``d`` given ``z``."""
        innovation = sensor.residual(z, sensor.observe(pose, moved(d)[seen]))
        whitened = np.linalg.solve(sensor_root, innovation.T).T
        return np.concatenate([np.linalg.solve(noise_root, d), whitened.ravel()])

    rng = np.random.default_rng(11)
    seen = np.asarray(sensor.visible(pose, truth), dtype=bool)
    draws, total = 1000, 0.0
    for _ in range(draws):
        noise = noise_root @ rng.standard_normal(2)
        actual = moved(noise)
        z = sensor.observe(pose, actual[seen]) + rng.standard_normal((3, 2)) @ sensor_root.T
        estimate = least_squares(residuals, np.zeros(2), args=(z,)).x
        total += float(np.sum((moved(estimate) - actual) ** 2))
    floor = anchor_floor(motion, sensor, control[None, :], pose, truth)
    assert abs(total / draws - floor) < MONTE_CARLO_SHARE * floor
    # a second landmark row of U can only lower the least; no landmark in view: the prior alone
    assert anchor_floor(motion, sensor, np.array([control, [3.0, -0.5]]), pose, truth) <= floor
    assert anchor_floor(motion, sensor, control[None, :], pose, truth + 100.0) > floor


def test_steps_and_distance_to_90_percent_mapped():
    # 10 landmarks: 90 % is 9, first reached at k = 3
    mapped = np.array([0, 4, 8, 9, 10])
    poses = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.0], [3.0, 10.0, 0.0], [4.0, 10.0, 0.0], [9.0, 9.0, 0.0]])
    assert steps_to_90(mapped, 10) == 3
    assert distance_to_90(mapped, poses, 10) == pytest.approx(5.0 + 6.0 + 1.0, abs=TOLERANCE)
    np.testing.assert_allclose(travelled(poses)[:4], [0.0, 5.0, 11.0, 12.0], atol=TOLERANCE)
    # 20 landmarks: 18 never reached
    assert steps_to_90(mapped, 20) is None
    assert distance_to_90(mapped, poses, 20) is None
    # mapped at the start: step 0, no distance
    assert steps_to_90(mapped, 0) == 0
    assert distance_to_90(mapped, poses, 0) == 0.0


def test_map_rmse_and_nees_of_the_mapped_landmarks():
    # errors (3, 4) and (0, 0): mean squared norm 25 / 2
    assert map_rmse(two_mapped(), TRUTH) == pytest.approx(math.sqrt(12.5), abs=TOLERANCE)
    # 3²/9 + 4²/16 + 0 + 0 = 2
    assert landmark_nees(two_mapped(), TRUTH) == pytest.approx(2.0, abs=TOLERANCE)


def test_nees_uses_the_joint_landmark_covariance():
    # one landmark, error (1, 1), covariance [[2, 1], [1, 2]]: inverse [[2, -1], [-1, 2]] / 3
    cov = np.eye(5)
    cov[3:, 3:] = [[2.0, 1.0], [1.0, 2.0]]
    belief = Belief(np.array([0.0, 0.0, 0.0, 1.0, 1.0]), cov, (0,))
    assert landmark_nees(belief, TRUTH) == pytest.approx(2.0 / 3.0, abs=TOLERANCE)


def test_metrics_of_an_empty_map_are_nan():
    robot_only = Belief.for_robot(np.zeros(3), np.eye(3))
    assert math.isnan(map_rmse(robot_only, TRUTH))
    assert math.isnan(landmark_nees(robot_only, TRUTH))


def test_robot_rmse_and_path_length():
    true = np.array([[0.0, 0.0, 0.0], [3.0, 4.0, 0.5], [3.0, 10.0, 1.0]])
    est = true + np.array([[0.0, 0.0, 0.3], [3.0, 4.0, -2.0], [0.0, 0.0, 0.0]])
    # position errors 0, 5, 0 (headings ignored): sqrt(25 / 3)
    assert robot_rmse(est, true) == pytest.approx(math.sqrt(25.0 / 3.0), abs=TOLERANCE)
    assert path_length(true) == pytest.approx(5.0 + 6.0, abs=TOLERANCE)


def test_a_run_reports_its_world_metrics():
    scenario = parse_scenario(GOOD + "\n[world]\nprior_std = 3.0\n")
    run = simulate(scenario, get_planner("greedy"), steps=5, seed=1)
    record = run.to_dict()
    unmapped = scenario.num_landmarks - len(run.final_belief.landmark_ids)
    assert record["mapped"] == len(run.final_belief.landmark_ids)
    assert record["landmarks"] == 3
    assert record["final_world_uncertainty"] == pytest.approx(
        run.final_trace + 2 * 9.0 * unmapped, abs=TOLERANCE
    )
    steps = np.diff(run.true_poses[:, :2], axis=0)
    assert record["path_length"] == pytest.approx(float(np.hypot(*steps.T).sum()), abs=TOLERANCE)
    for name in ("map_rmse", "robot_rmse", "landmark_nees"):
        assert record[name] is None or record[name] >= 0.0


def test_prior_std_defaults_and_is_validated():
    assert parse_scenario(GOOD).prior_std == DEFAULT_PRIOR_STD
    for bad, why in [("-1.0", "at least 0"), ("nan", "finite"), ('"wide"', "a number")]:
        with pytest.raises(ScenarioError, match=rf"^here: world\.prior_std must be.*{why}") as caught:
            parse_scenario(GOOD + f"\n[world]\nprior_std = {bad}\n", source="here")
        assert "\n" not in str(caught.value)
    tables = tomllib.loads(GOOD) | {"world": {"spread": 1.0}}
    with pytest.raises(ScenarioError, match=r"unknown field world\.spread"):
        scenario_from_tables(tables)


def test_bounds_default_to_the_landmarks_grown_by_the_sensor_range():
    # GOOD: landmarks (5, 5), (7, 0), (0, 8), start (0, 0), max_range 30
    scenario = parse_scenario(GOOD)
    np.testing.assert_array_equal(scenario.bounds, [[-30.0, -30.0], [37.0, 38.0]])
    unlimited = parse_scenario(GOOD.replace("max_range = 30.0\n", ""))
    margin = NOMINAL_RANGE
    np.testing.assert_array_equal(unlimited.bounds, [[-margin, -margin], [7.0 + margin, 8.0 + margin]])


def test_bounds_are_read_and_must_hold_the_landmarks():
    given = parse_scenario(GOOD + "\n[world]\nbounds = [[-1.0, -2.0], [10.0, 9.0]]\n")
    np.testing.assert_array_equal(given.bounds, [[-1.0, -2.0], [10.0, 9.0]])
    for bad, why in [
        (
            "[[0.0, 0.0], [6.0, 9.0]]",
            r"must contain the landmarks; landmarks\.positions\[1\] = \[7\.0, 0\.0\]",
        ),
        ("[[0.0, 0.0], [0.0, 9.0]]", r"is empty"),
        ("[[0.0, 0.0, 0.0], [8.0, 9.0, 1.0]]", r"world\.bounds must have shape"),
        ("[[0.0, 0.0], [8.0, inf]]", r"world\.bounds must be finite"),
    ]:
        with pytest.raises(ScenarioError, match=rf"^here: .*{why}") as caught:
            parse_scenario(GOOD + f"\n[world]\nbounds = {bad}\n", source="here")
        assert "\n" not in str(caught.value)


WORLDS = {
    # name: (landmarks, range [m], motion model, steps, travel budget [m])
    "world-35": (35, 20.0, "unicycle", 500, None),
    "random-20m": (40, 20.0, "odometry", 500, None),
    "grid-100": (100, 9.0, "unicycle", 500, None),
    "em-40": (20, 8.0, "unicycle", 1000, 400.0),
}


def test_the_benchmark_worlds_are_as_documented():
    for name, (count, reach, motion, steps, budget) in WORLDS.items():
        scenario = load_scenario(name)
        assert scenario.num_landmarks == count
        assert scenario.sensor.max_range == reach
        assert scenario.motion.name == motion
        assert (scenario.steps, scenario.max_distance) == (steps, budget)
        assert scenario.problem.max_distance == budget  # planners that pace their work see it
        assert scenario.belief is None  # the robot starts knowing no landmark
        run = simulate(scenario, get_planner("greedy"), steps=3, seed=0)
        assert run.mapped < count  # some of the world is left to discover


def test_em_40_has_the_em_exploration_numbers():
    """40 m × 40 m, range 1–8 m, ±60° of bearing at σ 0.5°, σ₀ = 1.2 m (Wang and Englot)."""
    scenario = load_scenario("em-40")
    np.testing.assert_array_equal(scenario.bounds, [[0.0, 0.0], [40.0, 40.0]])
    assert (scenario.sensor.min_range, scenario.sensor.max_range) == (1.0, 8.0)
    assert scenario.sensor.field_of_view == pytest.approx(math.radians(120.0), abs=TOLERANCE)
    assert scenario.sensor.noise_std[1] == pytest.approx(math.radians(0.5), abs=TOLERANCE)
    assert scenario.prior_std == 1.2


def generator_module():
    """benchmarks/make_worlds.py, loaded as a module."""
    return module_from_file("make_worlds", BENCHMARKS / "make_worlds.py")


def test_the_generator_writes_n_held_out_draws_and_refuses_a_bad_count(tmp_path):
    generator = generator_module()
    assert generator.main([str(tmp_path / "w"), "--held-out", "3"]) == 0
    names = sorted(path.name for path in (tmp_path / "w").iterdir())
    assert names == sorted(
        f"{world}{suffix}.toml" for world in WORLDS for suffix in ("-held-out", "-held-out-2", "-held-out-3")
    )
    second = load_scenario(tmp_path / "w" / "world-35-held-out-2.toml")
    assert not np.array_equal(
        second.landmarks, load_scenario(tmp_path / "w" / "world-35-held-out.toml").landmarks
    )
    for count in ("0", "101", "x"):
        with pytest.raises(SystemExit, match=f"--held-out must be an integer from 1 to 100, got {count}$"):
            generator.main([str(tmp_path / "v"), "--held-out", count])
    (tmp_path / "a-file").write_text("", encoding="utf-8")
    with pytest.raises(SystemExit, match=r"cannot write the worlds into .*a-file"):
        generator.main([str(tmp_path / "a-file")])


def test_the_benchmark_worlds_are_what_their_generator_writes(tmp_path):
    """The coordinates come from the stated seeds: generating them again gives the same files."""
    generator = generator_module()
    generator.write_worlds(tmp_path)
    shipped = resources.files("activeslam") / "scenarios"
    for name in WORLDS:
        assert (tmp_path / f"{name}.toml").read_text() == (shipped / f"{name}.toml").read_text()
