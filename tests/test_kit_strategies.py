"""The exported strategies: bad bounds fail when the strategy is built; drawn cases are valid."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from activeslam import Belief, Scenario
from activeslam.planning import PlanningProblem
from activeslam.testing import strategies as sts
from activeslam.testing.numerics import is_symmetric
from tolerances import EXACT_TOLERANCE


@pytest.mark.parametrize(
    ("strategy", "bounds", "message"),
    [
        (sts.poses, {"extent": -1.0}, "extent must be non-negative"),
        (sts.poses, {"extent": math.inf}, "extent must be a finite number"),
        (sts.landmark_layouts, {"min_landmarks": 3, "max_landmarks": 2}, "min_landmarks <= max_landmarks"),
        (sts.landmark_layouts, {"max_landmarks": 2.5}, "max_landmarks must be an integer"),
        (sts.landmark_layouts, {"min_distance": 0.0}, "0 < min_distance <= max_distance"),
        (sts.landmark_layouts, {"min_separation": -0.1}, "min_separation must be non-negative"),
        (sts.landmark_layouts, {"center": (0.0, 0.0, 0.0)}, "center must be a finite point"),
        (sts.landmark_layouts, {"max_landmarks": 40}, "min_distance is too small"),
        (sts.control_sets, {"min_size": 0}, "1 <= min_size <= max_size"),
        (sts.control_sets, {"min_speed": 3.0}, "min_speed <= max_speed"),
        (sts.control_sets, {"max_turn_rate": -1.0}, "max_turn_rate must be non-negative"),
        (sts.control_sets, {"max_turn_rate": 0.01, "max_size": 5}, "too small for 5 turn rates"),
        (sts.beliefs, {"max_landmarks": -1}, "min_landmarks <= max_landmarks"),
        (sts.beliefs, {"min_variance": 0.0}, "0 < min_eigenvalue <= max_eigenvalue"),
        (sts.beliefs, {"extent": float("nan")}, "extent must be a finite number"),
        (sts.beliefs, {"max_distance": 0.5}, "0 < min_distance <= max_distance"),
        (sts.beliefs, {"max_landmark_id": 2}, "max_landmark_id 2 leaves too few ids for 4 landmarks"),
        (sts.planning_problems, {"max_controls": 0}, "1 <= min_size <= max_size"),
        (sts.planning_problems, {"limited_range": "yes"}, "limited_range must be True, False or None"),
        (sts.scenarios, {"min_landmarks": 5}, "min_landmarks <= max_landmarks"),
        (sts.scenarios, {"max_controls": 0}, "max_controls must be at least 1"),
        (sts.scenarios, {"truth_noise": 1}, "truth_noise must be True, False or None"),
        (sts.scenarios, {"exact_belief": None}, "exact_belief must be True or False"),
    ],
)
def test_bad_bounds_fail_when_the_strategy_is_built(strategy, bounds, message):
    with pytest.raises(ValueError, match=message):
        strategy(**bounds)


@pytest.mark.parametrize(
    ("size", "bounds", "message"),
    [
        (0, {}, "size must be at least 1"),
        (2.0, {}, "size must be an integer"),
        (3, {"min_eigenvalue": 2.0, "max_eigenvalue": 1.0}, "0 < min_eigenvalue <= max_eigenvalue"),
    ],
)
def test_bad_matrix_bounds_fail_when_the_strategy_is_built(size, bounds, message):
    with pytest.raises(ValueError, match=message):
        sts.spd_matrices(size, **bounds)


def test_bounds_are_keyword_only():
    for strategy in (sts.poses, sts.landmark_layouts, sts.control_sets, sts.beliefs, sts.scenarios):
        with pytest.raises(TypeError):
            strategy(1)
    with pytest.raises(TypeError):
        sts.spd_matrices(3, 1e-3)


@given(extent=st.floats(0.0, 50.0), data=st.data())
def test_poses_lie_within_the_extent_with_wrapped_headings(extent, data):
    pose = data.draw(sts.poses(extent=extent))
    assert pose.shape == (3,)
    assert np.all(np.abs(pose[:2]) <= extent)
    assert -math.pi < pose[2] <= math.pi


@given(
    counts=st.tuples(st.integers(0, 6), st.integers(0, 6)).map(sorted),
    distances=st.tuples(st.floats(2.0, 20.0), st.floats(2.0, 20.0)).map(sorted),
    center=st.tuples(st.floats(-50, 50), st.floats(-50, 50)),
    data=st.data(),
)
def test_landmark_layouts_keep_their_distances(counts, distances, center, data):
    low, high = counts
    near, far = distances
    layout = data.draw(
        sts.landmark_layouts(
            min_landmarks=low,
            max_landmarks=high,
            center=center,
            min_distance=near,
            max_distance=far,
            min_separation=1.0,
        )
    )
    assert layout.shape[1] == 2
    assert low <= layout.shape[0] <= high
    reach = np.linalg.norm(layout - np.array(center), axis=1)
    assert np.all(reach >= near * (1 - EXACT_TOLERANCE))
    assert np.all(reach <= far * (1 + EXACT_TOLERANCE))
    for i in range(layout.shape[0]):
        for j in range(i):
            assert np.linalg.norm(layout[i] - layout[j]) >= 1.0 * (1 - EXACT_TOLERANCE)


@given(
    size=st.integers(1, 9),
    bounds=st.tuples(st.floats(1e-6, 1e3), st.floats(1e-6, 1e3)).map(sorted),
    data=st.data(),
)
def test_spd_matrices_have_their_eigenvalues_in_the_bounds(size, bounds, data):
    low, high = bounds
    matrix = data.draw(sts.spd_matrices(size, min_eigenvalue=low, max_eigenvalue=high))
    assert matrix.shape == (size, size)
    assert is_symmetric(matrix)
    eigenvalues = np.linalg.eigvalsh(matrix)
    assert eigenvalues[0] >= low * (1 - 1e-6)
    assert eigenvalues[-1] <= high * (1 + 1e-6)


@given(
    sizes=st.tuples(st.integers(1, 6), st.integers(1, 6)).map(sorted),
    speeds=st.tuples(st.floats(0.0, 3.0), st.floats(0.0, 3.0)).map(sorted),
    turn=st.floats(0.05, 2.0),
    data=st.data(),
)
def test_control_sets_are_distinct_rows_within_the_bounds(sizes, speeds, turn, data):
    low, high = sizes
    controls = data.draw(
        sts.control_sets(
            min_size=low, max_size=high, min_speed=speeds[0], max_speed=speeds[1], max_turn_rate=turn
        )
    )
    assert controls.shape[1] == 2
    assert low <= controls.shape[0] <= high
    assert np.unique(controls, axis=0).shape[0] == controls.shape[0]
    assert np.all((controls[:, 0] >= speeds[0]) & (controls[:, 0] <= speeds[1]))
    assert np.all(np.abs(controls[:, 1]) <= turn + EXACT_TOLERANCE)


@given(data=st.data(), max_landmark_id=st.one_of(st.none(), st.integers(5, 30)))
def test_beliefs_are_well_conditioned_with_landmarks_away_from_the_robot(data, max_landmark_id):
    belief = data.draw(
        sts.beliefs(max_landmarks=5, min_variance=1e-3, max_variance=0.5, max_landmark_id=max_landmark_id)
    )
    assert isinstance(belief, Belief)
    assert belief.num_landmarks <= 5
    eigenvalues = np.linalg.eigvalsh(belief.cov)
    assert eigenvalues[0] >= 1e-3 * (1 - 1e-6)
    assert eigenvalues[-1] <= 0.5 * (1 + 1e-6)
    reach = np.linalg.norm(belief.landmark_means - belief.robot_mean[:2], axis=1)
    assert np.all(reach >= 1.0 * (1 - EXACT_TOLERANCE))
    assert np.all(reach <= 15.0 * (1 + EXACT_TOLERANCE))
    if max_landmark_id is None:
        assert belief.landmark_ids == tuple(range(belief.num_landmarks))
    else:
        assert all(0 <= i <= max_landmark_id for i in belief.landmark_ids)


@given(data=st.data(), limited=st.one_of(st.none(), st.booleans()))
def test_planning_problems_use_the_registered_models(data, limited):
    problem = data.draw(sts.planning_problems(min_controls=2, max_controls=4, limited_range=limited))
    assert isinstance(problem, PlanningProblem)
    assert 2 <= problem.controls.shape[0] <= 4
    assert problem.motion.name == "unicycle"
    assert problem.sensor.name == "range_bearing"
    if limited is not None:
        assert (problem.sensor.max_range is not None) == limited


@given(scenario=sts.scenarios(min_landmarks=2, max_landmarks=3, max_controls=2, exact_belief=True))
def test_scenarios_hold_their_bounds_and_an_exact_belief(scenario):
    assert isinstance(scenario, Scenario)
    assert 2 <= scenario.num_landmarks <= 3
    assert 1 <= scenario.controls.shape[0] <= 2
    assert scenario.sensor.max_range is None
    assert scenario.belief is not None
    np.testing.assert_array_equal(scenario.belief.robot_mean, scenario.pose)
    np.testing.assert_array_equal(scenario.belief.landmark_means, scenario.landmarks)
