"""The closed loop: determinism, common random numbers, SPD covariance, Assumption III, NEES."""

from __future__ import annotations

import json
import tracemalloc
from dataclasses import replace

import numpy as np
import pytest
from hypothesis import given, settings

from activeslam import (
    ConfigurationError,
    ControlError,
    PlanResult,
    get_planner,
    load_scenario,
    metrics,
    simulate,
)
from activeslam.belief import Belief
from activeslam.cli import main
from activeslam.consistency import nees_study
from activeslam.metrics import nees_interval, world_error
from activeslam.observers import KEPT_SERIES, STANDARD_SERIES, OnStep, PerStep
from activeslam.scenario import parse_scenario, scenario_from_tables
from activeslam.simulate import SENSOR_STREAM, ClosedLoop, RunNoise, draw_noise, noise_factor, run_stream
from activeslam.testing.strategies import scenarios
from helpers import is_psd
from test_scenario import GOOD
from tolerances import EXACT_TOLERANCE


def test_same_seed_same_run_bit_for_bit():
    scenario = load_scenario("paper-7")
    first = simulate(scenario, get_planner("circular"), steps=30, seed=3)
    second = simulate(scenario, get_planner("circular"), steps=30, seed=3)
    for field in ("controls", "true_poses", "est_poses", "robot_covs", "trace", "states"):
        np.testing.assert_array_equal(getattr(first, field), getattr(second, field))
    np.testing.assert_array_equal(first.final_belief.cov, second.final_belief.cov)
    other = simulate(scenario, get_planner("circular"), steps=30, seed=4)
    assert not np.array_equal(first.true_poses, other.true_poses)


@pytest.mark.parametrize("index", [0, 1, 2])
def test_noise_is_the_same_whatever_the_planner_does(index):
    scenario = load_scenario("paper-3")
    run = simulate(scenario, get_planner("circular", index=index), steps=15, seed=11)
    process, _ = draw_noise(scenario, 15, 11)
    truth = scenario.pose
    for k, u in enumerate(run.controls):
        truth = scenario.motion.step(truth, u, process[k])
        np.testing.assert_array_equal(run.true_poses[k + 1], truth)


def test_covariance_stays_symmetric_positive_definite_over_500_steps():
    scenario = load_scenario("paper-3")
    smallest = []

    def check(k, belief):
        cov = belief.cov
        np.testing.assert_array_equal(cov, cov.T)
        smallest.append(np.linalg.eigvalsh(cov)[0])

    run = simulate(scenario, get_planner("circular", index=2), steps=500, seed=0, observers=[OnStep(check)])
    assert len(smallest) == 501
    assert min(smallest) > 0.0
    assert run.states[-1] == 3 + 2 * scenario.num_landmarks


@settings(max_examples=20)
@given(scenario=scenarios(truth_noise=False, exact_belief=True, limited_range=None))
def test_exact_truth_gives_zero_innovations(scenario):
    """truth_noise = false with an exact initial estimate: the estimate stays the truth."""
    run = simulate(scenario, get_planner("circular"), seed=0)
    np.testing.assert_allclose(run.est_poses, run.true_poses, rtol=0, atol=EXACT_TOLERANCE)
    belief = run.final_belief
    for landmark_id in belief.landmark_ids:
        np.testing.assert_allclose(
            belief.landmark_mean(landmark_id), scenario.landmarks[landmark_id], atol=EXACT_TOLERANCE
        )


def test_exact_truth_without_belief_section_initialises_landmarks_exactly():
    scenario = load_scenario("paper-7")
    document = {**scenario.document, "run": {"steps": 40, "truth_noise": False}}
    exact = scenario_from_tables(document)
    run = simulate(exact, get_planner("circular"), seed=0)
    np.testing.assert_allclose(run.est_poses, run.true_poses, rtol=0, atol=EXACT_TOLERANCE)
    np.testing.assert_allclose(run.final_belief.landmark_means, exact.landmarks, atol=EXACT_TOLERANCE)


def test_belief_section_starts_the_run_without_an_observation():
    scenario = load_scenario("paper-3")
    mean = [*scenario.pose, *scenario.landmarks[0]]
    document = {
        **scenario.document,
        "belief": {"mean": mean, "cov": (np.eye(5) * 0.04).tolist(), "landmark_ids": [0]},
    }
    with_belief = scenario_from_tables(document)
    run = simulate(with_belief, get_planner("circular"), steps=3, seed=0)
    assert run.trace[0] == pytest.approx(5 * 0.04)
    assert run.states[0] == 5
    assert run.states[1] == 3 + 2 * scenario.num_landmarks  # the others join at step 1


def test_short_run_nees_is_inside_its_95_percent_interval():
    """Over 40 Monte Carlo runs of 30 steps the average robot NEES is consistent."""
    summary = nees_study(
        load_scenario("paper-3"), get_planner("circular", index=2), runs=40, steps=30, seed=100
    )
    low, high = summary.interval
    assert low <= summary.time_average <= high


class OutsideU:
    name = "outside"

    def plan(self, belief, steps_left, problem):
        return PlanResult(np.array([9.0, 9.0]), np.array([[9.0, 9.0]]), (0,), None, 0, 0.0)


def test_a_control_outside_u_is_a_clear_error():
    with pytest.raises(ConfigurationError, match="planner 'outside' returned control"):
        simulate(load_scenario("paper-3"), OutsideU(), steps=2)


@pytest.mark.parametrize(("keyword", "value"), [("steps", 0), ("steps", 2.5), ("seed", -1)])
def test_bad_run_settings_are_rejected(keyword, value):
    with pytest.raises(ConfigurationError, match=keyword):
        simulate(load_scenario("paper-3"), get_planner("circular"), **{keyword: value})


DISCOVERING = (
    GOOD.replace("max_range = 30.0", "max_range = 2.0")
    .replace("[[5.0, 5.0], [7.0, 0.0], [0.0, 8.0]]", "[[1.0, 0.0], [3.2, 0.0], [10.0, 0.0]]")
    .replace("set = [[1.0, -0.5], [1.0, 0.0], [1.0, 0.5]]", "set = [[1.0, 0.0]]")
)
"""GOOD with a 2 m range and one control, straight east at 0.5 m a step from the origin
(no truth noise): the robot is at x = 0.5·k, so it sees landmark (1, 0) from k = 0
(range 1), landmark (3.2, 0) from k = 3 (ranges 3.2, 2.7, 2.2, then 1.7) and never
landmark (10, 0) within 5 steps (range 7.5 at k = 5)."""


def test_mapped_per_step_counts_the_landmarks_of_the_belief_at_each_step(tmp_path, capsys):
    seen = []
    run = simulate(
        parse_scenario(DISCOVERING),
        get_planner("greedy"),
        steps=5,
        observers=[OnStep(lambda k, belief: seen.append(len(belief.landmark_ids)))],
    )
    np.testing.assert_array_equal(run.true_poses[:, 0], 0.5 * np.arange(6))
    assert run.mapped_per_step.tolist() == [1, 1, 1, 2, 2, 2] == seen
    assert run.to_dict()["mapped_per_step"] == [1, 1, 1, 2, 2, 2]
    assert (run.mapped, run.num_landmarks) == (2, 3)
    path = tmp_path / "discovering.toml"
    path.write_text(DISCOVERING, encoding="utf-8")
    assert main(["simulate", str(path), "--planner", "greedy", "--steps", "5", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["mapped_per_step"] == [1, 1, 1, 2, 2, 2]


def test_the_truth_metrics_and_their_series_of_a_hand_worked_run(tmp_path, capsys):
    """DISCOVERING's truth is exact, so its map is: the world error is the third landmark,
    never mapped, at 2·prior_std²; the robot travels 0.5 m a step and never maps 90 %."""
    run = simulate(parse_scenario(DISCOVERING), get_planner("greedy"), steps=5)
    unmapped = 2 * run.prior_std**2
    assert run.world_error == pytest.approx(unmapped, abs=EXACT_TOLERANCE)
    np.testing.assert_allclose(run.travelled, 0.5 * np.arange(6), atol=EXACT_TOLERANCE)
    np.testing.assert_allclose(
        run.world_error_per_step, [2 * unmapped] * 3 + [unmapped] * 3, atol=EXACT_TOLERANCE
    )
    assert run.world_uncertainty_per_step[-1] == run.final_world_uncertainty
    assert (run.steps_to_90, run.distance_to_90) == (None, None)  # 2 of 3 is not 90 %
    record = run.to_dict()
    assert (record["steps_to_90"], record["distance_to_90"]) == (None, None)
    assert record["world_error"] == pytest.approx(unmapped, abs=EXACT_TOLERANCE)
    assert record["world_error_per_step"][0] == pytest.approx(2 * unmapped, abs=EXACT_TOLERANCE)
    assert run.landmark_nees_dof == 4
    path = tmp_path / "discovering.toml"
    path.write_text(DISCOVERING, encoding="utf-8")
    assert main(["simulate", str(path), "--planner", "greedy", "--steps", "5"]) == 0
    said = capsys.readouterr().out
    assert "2 of 3 landmarks; never 90 % mapped" in said
    assert f"world error         {run.world_error:.6g} m²" in said
    assert "with 4 dof" in said


def test_the_steps_and_distance_to_90_percent_of_a_run_that_maps_its_world():
    run = simulate(load_scenario("paper-3"), get_planner("greedy"), steps=4, seed=1)
    assert run.mapped_per_step[0] == run.num_landmarks  # all seen from the start
    assert (run.steps_to_90, run.distance_to_90) == (0, 0.0)
    assert run.travelled[-1] == pytest.approx(run.path_length, rel=EXACT_TOLERANCE)


def test_simulate_warns_when_the_final_landmark_nees_is_outside_its_99_percent_interval():
    """The same run, its final map moved 5 m east: errors far beyond what ``P`` says."""
    import activeslam.cli as cli

    honest = simulate(load_scenario("paper-3"), get_planner("greedy"), steps=4, seed=1)
    belief = honest.final_belief
    mean = belief.mean.copy()
    mean[3::2] += 5.0
    moved = replace(honest, final_belief=Belief(mean, belief.cov, belief.landmark_ids))
    lines = cli._world_lines(moved)
    _, high = nees_interval(moved.landmark_nees_dof)
    assert moved.landmark_nees > high
    assert lines[-1].startswith(
        f"warning: landmark NEES {moved.landmark_nees:.4g} outside its 99 % χ² interval"
    )
    assert "overconfident" in lines[-1]


def test_run_record_is_json_ready():
    run = simulate(load_scenario("paper-3"), get_planner("circular"), steps=4, seed=0)
    record = run.to_dict()
    assert len(record["trace"]) == 5
    assert record["final_trace"] == pytest.approx(record["trace"][-1])
    assert record["final_trace_per_state"] == pytest.approx(record["trace"][-1] / record["states"])
    assert is_psd(run.final_belief.cov)


def test_max_distance_ends_the_run_at_the_first_step_that_reaches_it():
    """GOOD's truth made noisy (about 0.5 m a step): the run stops at the first step whose
    true path length reaches 7.3 m, well before its 50 steps, and is the unlimited run's start."""
    run_table = "[run]\nsteps = 20\ntruth_noise = false"
    assert run_table in GOOD
    noisy = GOOD.replace(run_table, "[run]\nsteps = 50\ntruth_noise = true")
    scenario = parse_scenario(noisy + "max_distance = 7.3\n")
    assert scenario.max_distance == 7.3
    run = simulate(scenario, get_planner("circular"), seed=2)
    travelled = metrics.travelled(run.true_poses)
    assert travelled[-1] >= 7.3
    assert np.all(travelled[:-1] < 7.3)
    assert 0 < run.controls.shape[0] < 50
    assert run.true_poses.shape[0] == run.controls.shape[0] + 1 == run.trace.shape[0]
    unlimited = simulate(parse_scenario(noisy), get_planner("circular"), seed=2)
    assert unlimited.controls.shape[0] == 50
    np.testing.assert_array_equal(unlimited.true_poses[: len(run.true_poses)], run.true_poses)


class DistanceTravelled(PerStep):
    """A per-step series as a later issue adds one: the true distance travelled so far."""

    name = "distance_travelled"
    kept = True

    def value(self, step):
        if step.k == 0:
            self._last, self._total = step.true_pose, 0.0
        self._total += float(np.hypot(*(step.true_pose - self._last)[:2]))
        self._last = step.true_pose
        return self._total


def test_an_observer_records_a_series_of_its_own_and_starts_afresh_each_run():
    scenario, observer = load_scenario("paper-3"), DistanceTravelled()
    first = simulate(scenario, get_planner("greedy"), steps=6, seed=1, observers=[observer])
    again = simulate(scenario, get_planner("greedy"), steps=6, seed=1, observers=[observer])
    travelled = first.series["distance_travelled"]
    assert travelled.shape == (7,)
    assert travelled[0] == 0.0
    assert travelled[-1] == pytest.approx(first.path_length, rel=EXACT_TOLERANCE)
    np.testing.assert_array_equal(again.series["distance_travelled"], travelled)
    assert "distance_travelled" not in first.to_dict()  # kept only once it is a standard series


def test_the_standard_series_are_what_the_run_saw_at_each_step():
    seen = []
    run = simulate(
        load_scenario("paper-7"),
        get_planner("greedy"),
        steps=5,
        seed=2,
        observers=[OnStep(lambda k, b: seen.append(b))],
    )
    assert sorted(run.series) == sorted(kind.name for kind in STANDARD_SERIES)
    np.testing.assert_array_equal(run.states, [b.num_states for b in seen])
    np.testing.assert_array_equal(run.mapped_per_step, (run.states - 3) // 2)
    np.testing.assert_array_equal(run.est_poses, [b.robot_mean for b in seen])
    np.testing.assert_array_equal(run.trace, [np.trace(b.cov) for b in seen])
    assert run.regret is None
    assert sorted(run.kept_series()) == sorted(KEPT_SERIES)
    assert run.kept_series()["mapped_per_step"] == run.mapped_per_step.tolist()
    np.testing.assert_array_equal(
        run.world_error_per_step, [world_error(b, run.landmarks, run.prior_std) for b in seen]
    )


def test_observers_that_are_none_or_record_one_name_twice_are_refused():
    scenario = load_scenario("paper-3")
    with pytest.raises(ConfigurationError, match=r"^observers must be a list of Observers"):
        simulate(scenario, get_planner("greedy"), steps=2, observers=OnStep(print))
    with pytest.raises(ConfigurationError, match=r"^observers\[1\] must be an Observer"):
        simulate(scenario, get_planner("greedy"), steps=2, observers=[OnStep(print), print])

    class Again(DistanceTravelled):
        name = "trace"

    with pytest.raises(ConfigurationError, match="two observers of the run record a series named 'trace'"):
        simulate(scenario, get_planner("greedy"), steps=2, observers=[Again()])


# --- the closed loop a step at a time (ClosedLoop) --------------------------------------------


def same_run(first, second) -> None:
    """Two runs equal bit for bit, timings apart."""
    np.testing.assert_array_equal(first.controls, second.controls)
    np.testing.assert_array_equal(first.control_indices, second.control_indices)
    for name in first.series:
        np.testing.assert_array_equal(first.series[name], second.series[name], err_msg=name)
    np.testing.assert_array_equal(first.final_belief.mean, second.final_belief.mean)
    np.testing.assert_array_equal(first.final_belief.cov, second.final_belief.cov)
    assert first.final_belief.landmark_ids == second.final_belief.landmark_ids


@pytest.mark.parametrize(("scenario", "planner"), [("paper-7", "greedy"), ("world-35", "explore")])
def test_a_closed_loop_driven_by_hand_is_simulate_bit_for_bit(scenario, planner):
    """The controls chosen outside the loop, by row index or as control values, as an
    agent would: the same run as ``simulate``'s, which steps through the same loop."""
    world = load_scenario(scenario)
    run = simulate(world, get_planner(planner), steps=12, seed=3)
    by_index, by_value = ClosedLoop(world, steps=12, seed=3), ClosedLoop(world, steps=12, seed=3)
    for index in run.control_indices:
        by_index.step(int(index))
        step = by_value.step(world.problem.controls[index].tolist())
    assert by_index.done
    assert (step.k, step.steps_left) == (12, 0)
    for loop in (by_index, by_value):
        same_run(loop.finish(), run)
        assert loop.finish().planner == "none"


def test_a_closed_loop_refuses_a_control_outside_u_and_a_step_after_its_end():
    scenario = load_scenario("paper-3")
    loop = ClosedLoop(scenario, steps=2, seed=0)
    before = loop.belief
    for bad in (3, -1, True, [9.0, 9.0], [1.0], "fast"):
        with pytest.raises(ControlError, match="control"):
            loop.step(bad)
    assert loop.k == 0
    np.testing.assert_array_equal(loop.belief.cov, before.cov)
    loop.step(0)
    loop.step(1)
    with pytest.raises(ControlError, match="the run is over at step 2 of 2"):
        loop.step(0)
    assert loop.finish().controls.shape == (2, 2)


def test_a_closed_loop_finished_early_is_the_start_of_the_whole_run():
    scenario = load_scenario("paper-3")
    run = simulate(scenario, get_planner("circular"), steps=6, seed=1)
    loop = ClosedLoop(scenario, steps=6, seed=1)
    for index in run.control_indices[:3]:
        loop.step(int(index))
    early = loop.finish()
    np.testing.assert_array_equal(early.true_poses, run.true_poses[:4])
    np.testing.assert_array_equal(early.trace, run.trace[:4])
    with pytest.raises(ControlError, match="over"):
        loop.step(0)


def test_the_sensor_noise_drawn_step_by_step_is_the_whole_run_drawn_at_once():
    scenario = load_scenario("world-35")
    _, whole = draw_noise(scenario, 20, 4)
    stream = run_stream(4, SENSOR_STREAM)
    at_once = (
        stream.standard_normal((21, scenario.num_landmarks, 2)) @ noise_factor(scenario.sensor.noise_cov).T
    )
    np.testing.assert_array_equal(whole, at_once)
    noise = RunNoise(scenario, 20, 4)
    for k in range(21):
        np.testing.assert_array_equal(noise.sensor(), whole[k])


def test_a_long_run_in_a_large_world_starts_without_holding_its_whole_noise():
    """1000 landmarks and 10⁶ steps: the sensor noise of the whole run would be 16 GB; the
    first step allocates what the process noise (16 MB) and one step need."""
    world = load_scenario("world-35")
    x, y = np.meshgrid(np.arange(40) * 2.5 + 1.0, np.arange(25) * 4.0 + 1.0)
    tables = {
        **world.document,
        "landmarks": {"positions": np.column_stack([x.ravel(), y.ravel()]).tolist()},
        "run": {"steps": 1_000_000, "truth_noise": True},
    }
    scenario = scenario_from_tables(tables)
    assert (scenario.num_landmarks, scenario.steps) == (1000, 1_000_000)
    tracemalloc.start()
    try:
        loop = ClosedLoop(scenario, seed=0)
        loop.step(0)
        _, peak = tracemalloc.get_traced_memory()
    finally:
        tracemalloc.stop()
    assert loop.k == 1
    assert peak < 100 * 2**20, f"{peak / 2**20:.0f} MiB"
