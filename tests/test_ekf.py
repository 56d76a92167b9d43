"""SlamEKF: covariance monotonicity, augmentation, filterpy agreement, bad input, failed steps."""

from __future__ import annotations

import inspect
from pathlib import Path

import filterpy
import numpy as np
import pytest
from filterpy.kalman import ExtendedKalmanFilter
from hypothesis import given
from hypothesis import strategies as st

from activeslam import (
    Belief,
    ConfigurationError,
    ControlError,
    FilterError,
    ObservationError,
    SlamEKF,
    get_motion_model,
    get_planner,
    get_sensor_model,
    load_scenario,
    simulate,
)
from activeslam.belief import landmark_slice
from activeslam.ekf import UPDATES, FilterSettings, invariant_frame, invariant_retraction
from activeslam.testing.strategies import beliefs, control_sets, landmark_layouts
from helpers import is_psd
from tolerances import EXACT_TOLERANCE

MOTION = get_motion_model("unicycle", dt=0.5, noise_std=[0.1, 0.05])
SENSOR = get_sensor_model("range_bearing", noise_std=[0.8, 0.03])


def observed(belief: Belief, noise: np.ndarray | None = None) -> dict[int, np.ndarray]:
    """Observations of every landmark in the belief, at its estimate (zero innovation)."""
    z = SENSOR.observe(belief.robot_mean, belief.landmark_means)
    if noise is not None:
        z = z + noise[: z.shape[0]]
    return {landmark_id: z[slot] for slot, landmark_id in enumerate(belief.landmark_ids)}


def snapshot(ekf: SlamEKF) -> tuple[np.ndarray, np.ndarray, tuple[int, ...]]:
    belief = ekf.belief
    return belief.mean.copy(), belief.cov.copy(), belief.landmark_ids


@given(belief=beliefs(min_landmarks=1), noise=st.lists(st.floats(-0.5, 0.5), min_size=8, max_size=8))
def test_update_never_increases_covariance(belief, noise):
    ekf = SlamEKF(belief, MOTION, SENSOR)
    ekf.update(observed(belief, np.array(noise).reshape(4, 2)))
    after = ekf.belief.cov
    assert is_psd(belief.cov - after)
    assert np.trace(after) <= np.trace(belief.cov) * (1 + EXACT_TOLERANCE)
    assert is_psd(after)


@given(belief=beliefs(), controls=control_sets(max_size=1))
def test_prediction_only_adds_uncertainty(belief, controls):
    """Prediction: P⁺ − F1 P F1ᵀ ⪰ 0, landmarks untouched, log det never falls.

    For the unicycle det F1 = 1, so log det(P⁺) ≥ log det(P). The trace alone can fall
    (see the next test), so it is not what is asserted here.
    """
    ekf = SlamEKF(belief, MOTION, SENSOR)
    ekf.predict(controls[0])
    after = ekf.belief.cov
    f1, _ = MOTION.jacobians(belief.robot_mean, controls[0])
    full = np.eye(belief.num_states)
    full[:3, :3] = f1
    assert is_psd(after - full @ belief.cov @ full.T)
    np.testing.assert_array_equal(after[3:, 3:], belief.cov[3:, 3:])
    assert np.linalg.slogdet(after)[1] >= np.linalg.slogdet(belief.cov)[1] - EXACT_TOLERANCE


def test_prediction_can_lower_the_trace_of_a_correlated_covariance():
    """A counter-example to "prediction never decreases trace(P)": the shear F1 moves
    variance between heading and position, so a strong x–φ correlation can shrink
    ``trace(F1 P F1ᵀ)`` below ``trace(P)`` when the process noise is small."""
    quiet = get_motion_model("unicycle", dt=1.0, noise_std=[0.0, 0.0])
    cov = np.array([[1.0, 0.0, 0.099], [0.0, 1e-3, 0.0], [0.099, 0.0, 0.01]])
    belief = Belief(np.array([0.0, 0.0, np.pi / 2]), cov)
    ekf = SlamEKF(belief, quiet, SENSOR)
    ekf.predict([1.0, 0.0])
    assert np.trace(ekf.belief.cov) < np.trace(cov)


@given(belief=beliefs(max_landmarks=2), data=st.data())
def test_augmentation_keeps_existing_blocks_and_uses_the_updated_pose(belief, data):
    new = data.draw(
        landmark_layouts(min_landmarks=1, max_landmarks=2, center=belief.robot_mean[:2], min_distance=2.0)
    )
    ids = [100 + 7 * i for i in range(new.shape[0])][::-1]  # given in descending id order
    z_new = SENSOR.observe(belief.robot_mean, new)
    observations = observed(belief) | {i: z_new[j] for j, i in enumerate(ids)}

    reference = SlamEKF(belief, MOTION, SENSOR)
    reference.update(observed(belief))
    updated = reference.belief

    ekf = SlamEKF(belief, MOTION, SENSOR)
    ekf.update(observations)
    after = ekf.belief
    n = belief.num_states
    assert after.landmark_ids == belief.landmark_ids + tuple(sorted(ids))
    np.testing.assert_allclose(after.cov[:n, :n], updated.cov, rtol=0, atol=EXACT_TOLERANCE)
    assert is_psd(after.cov)
    for j, landmark_id in enumerate(ids):
        expected = SENSOR.inverse(updated.robot_mean, z_new[j : j + 1])[0]
        np.testing.assert_allclose(after.landmark_mean(landmark_id), expected, atol=EXACT_TOLERANCE)


@given(belief=beliefs(min_landmarks=1))
def test_update_equals_the_textbook_equations(belief):
    """filterpy's Joseph-form update equals eq. (7)–(8): P − K S Kᵀ."""
    ekf = SlamEKF(belief, MOTION, SENSOR)
    ekf.update(observed(belief))
    h_robot, h_landmark = SENSOR.jacobians(belief.robot_mean, belief.landmark_means)
    m = belief.num_landmarks
    h = np.zeros((2 * m, belief.num_states))
    for slot in range(m):
        h[2 * slot : 2 * slot + 2, :3] = h_robot[slot]
        h[2 * slot : 2 * slot + 2, landmark_slice(slot)] = h_landmark[slot]
    s = h @ belief.cov @ h.T + np.kron(np.eye(m), SENSOR.noise_cov)
    k = belief.cov @ h.T @ np.linalg.inv(s)
    expected = belief.cov - k @ s @ k.T
    scale = np.abs(belief.cov).max()
    np.testing.assert_allclose(ekf.belief.cov, expected, rtol=0, atol=1e-8 * scale)
    np.testing.assert_allclose(ekf.belief.mean, belief.mean, atol=EXACT_TOLERANCE)


def test_an_empty_observation_set_changes_nothing():
    belief = Belief(np.zeros(3), np.eye(3) * 0.01)
    ekf = SlamEKF(belief, MOTION, SENSOR)
    ekf.update({})
    np.testing.assert_array_equal(ekf.belief.cov, belief.cov)
    np.testing.assert_array_equal(ekf.belief.mean, belief.mean)


BAD_OBSERVATIONS = [
    ({0: [1.0, float("nan")]}, "must be finite"),
    ({0: [1.0, 0.2, 0.3]}, r"must have shape \(2,\)"),
    ({0: [[1.0, 0.2]]}, r"must have shape \(2,\)"),
    ({0: "far"}, "not numeric"),
    ({"a": [1.0, 0.2]}, "landmark id must be an integer"),
    ({True: [1.0, 0.2]}, "landmark id must be an integer"),
    ({1.5: [1.0, 0.2]}, "landmark id must be an integer"),
    ({-5: [1.0, 0.2]}, "landmark id must be non-negative, got -5"),
    ({np.int64(-1): [1.0, 0.2]}, "landmark id must be non-negative, got -1"),
    ([(0, [1.0, 0.2])], "observations must map"),
]


@pytest.mark.parametrize(("observations", "message"), BAD_OBSERVATIONS)
def test_bad_observations_are_rejected_and_change_nothing(observations, message):
    belief = Belief(np.array([0.0, 0.0, 0.0, 3.0, 4.0]), np.eye(5) * 0.1, (0,))
    ekf = SlamEKF(belief, MOTION, SENSOR)
    before = snapshot(ekf)
    # A valid new landmark beside the bad entry must not be half-added either.
    if isinstance(observations, dict):
        observations = {**observations, 9: [2.0, 0.1]}
    with pytest.raises(ObservationError, match=message):
        ekf.update(observations)
    after = snapshot(ekf)
    np.testing.assert_array_equal(after[0], before[0])
    np.testing.assert_array_equal(after[1], before[1])
    assert after[2] == before[2]


@pytest.mark.parametrize("control", [[1.0], [1.0, float("inf")], "go"])
def test_bad_controls_are_rejected_and_change_nothing(control):
    belief = Belief(np.zeros(3), np.eye(3) * 0.1)
    ekf = SlamEKF(belief, MOTION, SENSOR)
    with pytest.raises(ControlError, match="control"):
        ekf.predict(control)
    np.testing.assert_array_equal(ekf.belief.cov, belief.cov)


class FailsToInitialise:
    """The range-bearing sensor, except that adding a landmark to the state fails."""

    def __getattr__(self, name):
        return getattr(SENSOR, name)

    def inverse(self, pose, z):
        raise RuntimeError("inverse observation failed")


class FailsToMove:
    """The unicycle, except that moving the pose fails."""

    def __getattr__(self, name):
        return getattr(MOTION, name)

    def step(self, pose, u, noise=None):
        raise RuntimeError("motion step failed")


def test_an_update_that_fails_after_correcting_changes_nothing():
    belief = Belief(np.array([0.0, 0.0, 0.0, 3.0, 4.0]), np.eye(5) * 0.1, (0,))
    ekf = SlamEKF(belief, MOTION, FailsToInitialise())
    before = snapshot(ekf)
    with pytest.raises(RuntimeError, match="inverse observation failed"):
        ekf.update({0: [5.5, 0.9], 9: [2.0, 0.1]})  # landmark 0 corrects, then 9 fails to join
    after = snapshot(ekf)
    np.testing.assert_array_equal(after[0], before[0])
    np.testing.assert_array_equal(after[1], before[1])
    assert after[2] == before[2]


def test_a_prediction_that_fails_in_the_motion_model_changes_nothing():
    belief = Belief(np.zeros(3), np.eye(3) * 0.1)
    ekf = SlamEKF(belief, FailsToMove(), SENSOR)
    with pytest.raises(RuntimeError, match="motion step failed"):
        ekf.predict([1.0, 0.2])
    np.testing.assert_array_equal(ekf.belief.mean, belief.mean)
    np.testing.assert_array_equal(ekf.belief.cov, belief.cov)


def test_no_private_attribute_of_filterpy_is_written(monkeypatch):
    """SlamEKF uses filterpy's public interface only: a probe on the filter's
    ``__setattr__`` records every attribute set from code outside filterpy itself, through
    predictions, a correction, landmarks joining the state and rejected input."""
    filterpy_code = Path(filterpy.__file__).parent
    written: set[str] = set()
    set_attribute = ExtendedKalmanFilter.__setattr__

    def recording(self, name, value):
        caller = inspect.currentframe().f_back
        if not Path(caller.f_code.co_filename).is_relative_to(filterpy_code):
            written.add(name)
        set_attribute(self, name, value)

    monkeypatch.setattr(ExtendedKalmanFilter, "__setattr__", recording)
    ekf = SlamEKF(Belief(np.array([0.0, 0.0, 0.0, 3.0, 4.0]), np.eye(5) * 0.1, (0,)), MOTION, SENSOR)
    ekf.predict([1.0, 0.2])
    ekf.update({0: [4.5, 0.8], 4: [2.0, 0.1]})
    ekf.predict([1.0, -0.2])
    ekf.update({0: [4.0, 0.9], 4: [1.8, 0.2], 7: [6.0, -1.0]})
    with pytest.raises(ObservationError):
        ekf.update({4: [1.0, float("nan")], 8: [3.0, 0.0]})
    with pytest.raises(ControlError):
        ekf.predict([1.0])
    assert ekf.belief.landmark_ids == (0, 4, 7)
    assert {"x", "P", "F", "Q"} <= written, f"the probe saw only {sorted(written)}"
    assert not [name for name in written if name.startswith("_")], f"written: {sorted(written)}"


def paper3_filter(update: str = "standard") -> SlamEKF:
    """The paper-3 scenario's filter at its initial pose, no landmarks yet."""
    scenario = load_scenario("paper-3")
    pose_cov = np.diag(np.square(scenario.pose_std))
    belief = Belief.for_robot(scenario.pose, pose_cov)
    return SlamEKF(belief, scenario.motion, scenario.sensor, FilterSettings(update))


@pytest.mark.parametrize(
    ("seen", "step", "message"),
    [
        (
            {3: [4.0, 0.5]},
            lambda ekf: ekf.update({5: [1e300, 0.1]}),
            r"update with landmarks \[5\] .*not finite",
        ),
        (
            {3: [4.0, 0.5]},
            lambda ekf: ekf.predict([1e300, 0.0]),
            r"predict with control \[1e\+300, 0.0\] .*not finite",
        ),
        # landmark 5 joins at range 0, i.e. at the robot's estimated position; seeing it again fails
        (
            {3: [4.0, 0.5], 5: [0.0, 0.1]},
            lambda ekf: ekf.update({5: [1.0, 0.1]}),
            r"jacobian of landmarks \[5\] is not finite",
        ),
    ],
)
@pytest.mark.parametrize("update", UPDATES)
def test_a_step_that_would_break_the_estimate_is_refused_and_changes_nothing(seen, step, message, update):
    ekf = paper3_filter(update)
    ekf.update(seen)
    before = snapshot(ekf)
    with pytest.raises(FilterError, match=message):
        step(ekf)
    after = snapshot(ekf)
    np.testing.assert_array_equal(after[0], before[0])
    np.testing.assert_array_equal(after[1], before[1])
    assert after[2] == before[2]
    ekf.predict([1.0, 0.1])  # and the filter keeps working
    ekf.update({3: [3.5, 0.6]})
    assert is_psd(ekf.belief.cov)


# --- the iterated and invariant updates ([filter] update) -------------------------------------

ITERATED = [FilterSettings("iterated"), FilterSettings("invariant")]


def relative_difference(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1.0))


@pytest.mark.parametrize("settings", ITERATED, ids=lambda s: s.update)
@given(belief=beliefs(min_landmarks=1))
def test_an_iterated_update_of_zero_innovation_is_the_standard_update(settings, belief):
    """With z = h(x̂⁻) every iterate is the prediction and the covariance the standard
    update's: what the look-ahead engine predicts with, whichever update the filter runs."""
    standard, other = SlamEKF(belief, MOTION, SENSOR), SlamEKF(belief, MOTION, SENSOR, settings)
    standard.update(observed(belief))
    other.update(observed(belief))
    assert relative_difference(other.belief.mean, standard.belief.mean) <= EXACT_TOLERANCE
    assert relative_difference(other.belief.cov, standard.belief.cov) <= EXACT_TOLERANCE


@given(belief=beliefs(min_landmarks=1), noise=st.lists(st.floats(-0.5, 0.5), min_size=8, max_size=8))
def test_one_iteration_of_the_iterated_update_is_the_standard_update(belief, noise):
    """The iterated EKF's first Gauss–Newton step is the EKF update, innovation or not."""
    z = observed(belief, np.array(noise).reshape(4, 2))
    standard, once = (
        SlamEKF(belief, MOTION, SENSOR),
        SlamEKF(belief, MOTION, SENSOR, FilterSettings("iterated", 1)),
    )
    standard.update(z)
    once.update(z)
    assert relative_difference(once.belief.mean, standard.belief.mean) <= EXACT_TOLERANCE
    assert relative_difference(once.belief.cov, standard.belief.cov) <= EXACT_TOLERANCE


def test_the_iterated_update_converges_where_one_linearisation_does_not():
    """A landmark seen far off its estimate: the iterates approach the least-squares fit, so
    the predicted measurement at the iterated estimate is closer to z than the EKF's."""
    belief = Belief(np.array([0.0, 0.0, 0.0, 6.0, 0.0]), np.diag([0.01, 0.01, 0.01, 9.0, 9.0]), (0,))
    z = {0: np.array([5.0, 0.8])}
    residuals = {}
    for settings in (FilterSettings(), FilterSettings("iterated", 10)):
        ekf = SlamEKF(belief, MOTION, SENSOR, settings)
        ekf.update(z)
        after = ekf.belief
        residuals[settings.update] = np.abs(SENSOR.observe(after.robot_mean, after.landmark_means)[0] - z[0])
    assert residuals["iterated"][1] < residuals["standard"][1]


def test_the_invariant_frame_and_its_retraction():
    mean = np.array([1.0, -2.0, 0.3, 4.0, 5.0, -3.0, 0.5])
    frame = invariant_frame(mean)
    np.testing.assert_allclose(frame @ invariant_frame(-mean), np.eye(7), rtol=0, atol=EXACT_TOLERANCE)
    np.testing.assert_array_equal(invariant_retraction(mean, np.zeros(7)), mean)
    # to first order the retraction moves the state by T ξ; the remainder shrinks as ε²
    xi = np.array([0.3, -0.2, 0.5, 0.1, 0.4, -0.6, 0.2])
    remainders = [
        np.abs(invariant_retraction(mean, e * xi) - mean - e * frame @ xi).max() for e in (1e-2, 1e-3)
    ]
    assert remainders[1] < remainders[0] / 50
    # a pure turn rotates every position about the origin, the distances between them kept
    turned = invariant_retraction(mean, np.array([0.0, 0.0, 0.7, 0.0, 0.0, 0.0, 0.0]))
    points, moved = mean[[0, 1, 3, 4, 5, 6]].reshape(3, 2), turned[[0, 1, 3, 4, 5, 6]].reshape(3, 2)
    np.testing.assert_allclose(
        np.linalg.norm(moved, axis=1), np.linalg.norm(points, axis=1), atol=EXACT_TOLERANCE
    )
    assert turned[2] == pytest.approx(1.0)


@pytest.mark.parametrize(
    ("fields", "message"),
    [
        ({"update": "fej"}, r"update must be one of 'standard', 'iterated', 'invariant', got 'fej'"),
        ({"iterations": 0}, r"iterations must be at least 1"),
        ({"iterations": True}, r"iterations must be an integer"),
    ],
)
def test_bad_filter_settings_name_the_field(fields, message):
    with pytest.raises(ConfigurationError, match=message):
        FilterSettings(**fields)


def test_one_filterpy_filter_serves_every_step_of_a_size(monkeypatch):
    """filterpy's filter is built when the state's size changes (landmarks join), not every
    step: a run of paper-7, whose landmarks all join the pose at the first update (an
    augmentation, no filtering), builds one, of the 17 states, however long it runs."""
    built: list[int] = []
    construct = ExtendedKalmanFilter.__init__

    def counting(self, dim_x, dim_z, dim_u=0):
        built.append(dim_x)
        construct(self, dim_x, dim_z, dim_u)

    monkeypatch.setattr(ExtendedKalmanFilter, "__init__", counting)
    scenario = load_scenario("paper-7")
    run = simulate(scenario, get_planner("circular"), steps=25, seed=0)
    assert run.states[-1] == 17
    assert built == [17]
