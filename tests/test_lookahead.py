"""The look-ahead engine: equal to the filter under zero innovation, exhaustive, bounded."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from activeslam import Belief, ConfigurationError, SlamEKF, get_objective
from activeslam.lookahead import TIE_TOLERANCE, LookaheadEngine
from activeslam.planning import PlanningProblem
from activeslam.scenario import load_scenario, scenario_from_tables
from activeslam.simulate import initial_belief
from activeslam.testing.strategies import beliefs, control_sets, scenarios
from tolerances import EXACT_TOLERANCE

TRACE = get_objective("trace")


def zero_innovation_observations(ekf: SlamEKF) -> dict[int, np.ndarray]:
    """z = h(x̂_{k+1|k}) for the landmarks in the state seen from the predicted pose."""
    belief = ekf.belief
    landmarks = belief.landmark_means
    sensor = ekf.sensor
    z = sensor.observe(belief.robot_mean, landmarks)
    seen = sensor.visible(belief.robot_mean, landmarks)
    return {belief.landmark_ids[i]: z[i] for i in np.flatnonzero(seen)}


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


@settings(max_examples=40)
@given(scenario=scenarios(limited_range=None, max_controls=3), data=st.data())
def test_engine_equals_the_filter_fed_zero_innovations(scenario, data):
    belief = initial_belief(scenario, seed=0)
    count = scenario.controls.shape[0]
    indices = data.draw(st.lists(st.integers(0, count - 1), min_size=1, max_size=6))
    engine = LookaheadEngine(scenario.problem, TRACE)
    ekf = SlamEKF(belief, scenario.motion, scenario.sensor)
    for (pose, cov), index in zip(engine.rollout(belief, indices), indices, strict=True):
        ekf.predict(scenario.controls[index])
        ekf.update(zero_innovation_observations(ekf))
        np.testing.assert_allclose(pose, ekf.belief.robot_mean, rtol=0, atol=EXACT_TOLERANCE)
        assert relative_error(cov, ekf.belief.cov) <= EXACT_TOLERANCE


def test_engine_follows_a_changing_observed_set():
    """With a limited range, landmarks leave and re-enter the view along the sequence."""
    base = load_scenario("paper-7")
    document = {**base.document, "sensor": {**base.document["sensor"], "max_range": 9.0}}
    scenario = scenario_from_tables(document)
    belief = initial_belief(scenario, seed=2)
    engine = LookaheadEngine(scenario.problem, TRACE)
    indices = [0] * 6 + [6] * 6 + [3] * 6
    ekf = SlamEKF(belief, scenario.motion, scenario.sensor)
    seen_sets = set()
    for (_, cov), index in zip(engine.rollout(belief, indices), indices, strict=True):
        ekf.predict(scenario.controls[index])
        observations = zero_innovation_observations(ekf)
        seen_sets.add(frozenset(observations))
        ekf.update(observations)
        assert relative_error(cov, ekf.belief.cov) <= EXACT_TOLERANCE
    assert len(seen_sets) > 1


def brute_force(engine: LookaheadEngine, belief, horizon: int) -> tuple[tuple[int, ...], float]:
    """Every sequence of U^N rolled out one by one; ties to the lexicographic first."""
    count = engine.problem.controls.shape[0]
    best, best_value = None, np.inf
    for sequence in itertools.product(range(count), repeat=horizon):
        value = engine.evaluate(belief, sequence)
        if best is None or value < best_value - TIE_TOLERANCE * abs(best_value):
            best, best_value = sequence, value
    return best, best_value


@settings(max_examples=30)
@given(
    belief=beliefs(max_landmarks=3),
    controls=control_sets(max_size=3),
    horizon=st.integers(1, 3),
    objective=st.sampled_from(["trace", "logdet", "max_eig", "landmark_trace"]),
)
def test_exhaustive_search_equals_brute_force(belief, controls, horizon, objective):
    scenario = load_scenario("paper-3")
    problem = PlanningProblem(scenario.motion, scenario.sensor, controls)
    engine = LookaheadEngine(problem, get_objective(objective))
    found = engine.search(belief, horizon)
    sequence, value = brute_force(engine, belief, horizon)
    assert found.indices == sequence
    assert found.objective == pytest.approx(value, rel=EXACT_TOLERANCE, abs=EXACT_TOLERANCE)
    count = controls.shape[0]
    assert found.nodes == sum(count**d for d in range(1, horizon + 1))


def test_ties_go_to_the_lexicographically_first_sequence():
    """Mirror-image turns tie for a robot alone at heading 0: the lowest indices win."""
    scenario = load_scenario("paper-3")
    mirror_turns = np.array([[1.0, 0.3], [1.0, -0.3]])
    problem = PlanningProblem(scenario.motion, scenario.sensor, mirror_turns)
    alone = Belief(np.zeros(3), np.eye(3) * 0.01)
    found = LookaheadEngine(problem, TRACE).search(alone, 3)
    assert found.indices == (0, 0, 0)
    mirror_turns_reversed = PlanningProblem(scenario.motion, scenario.sensor, mirror_turns[::-1])
    assert LookaheadEngine(mirror_turns_reversed, TRACE).search(alone, 3).indices == (0, 0, 0)


def test_chunked_search_equals_one_batch():
    scenario = load_scenario("paper-7")
    belief = initial_belief(scenario)
    whole = LookaheadEngine(scenario.problem, TRACE).search(belief, 3)
    tiny = LookaheadEngine(scenario.problem, TRACE, max_memory_mb=0.01).search(belief, 3)
    assert tiny.indices == whole.indices
    assert tiny.objective == pytest.approx(whole.objective, rel=EXACT_TOLERANCE)
    assert tiny.nodes == whole.nodes


def test_zero_landmarks_and_bad_sequences():
    scenario = load_scenario("paper-3")
    engine = LookaheadEngine(scenario.problem, TRACE)
    alone = Belief(np.zeros(3), np.eye(3) * 1e-4)
    assert len(engine.search(alone, 2).indices) == 2
    with pytest.raises(ConfigurationError, match="row indices of U"):
        engine.rollout(alone, [5])
    with pytest.raises(ConfigurationError, match="horizon must be at least 1"):
        engine.search(alone, 0)
