"""The built-in models: Jacobians, batching, inverse observation, visibility, options."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from activeslam import ConfigurationError, get_motion_model, get_sensor_model
from activeslam.models import MotionModel, SensorModel, wrap_angle
from activeslam.testing.strategies import control_sets, landmark_layouts, poses
from helpers import numerical_jacobian
from tolerances import EXACT_TOLERANCE, JACOBIAN_TOLERANCE

UNICYCLE = get_motion_model("unicycle", dt=0.7, noise_std=[0.1, 0.05])
SENSOR = get_sensor_model("range_bearing", noise_std=[0.5, 0.02])


def test_built_in_models_satisfy_the_protocols():
    assert isinstance(UNICYCLE, MotionModel)
    assert isinstance(SENSOR, SensorModel)


@given(pose=poses(), controls=control_sets(max_size=1))
def test_unicycle_jacobians_equal_finite_differences(pose, controls):
    u = controls[0]
    f1, f2 = UNICYCLE.jacobians(pose, u)

    def unwrapped(p, noise=None):
        # Differentiate the continuous map: heading unwrapped around the nominal next pose.
        nominal = UNICYCLE.step(pose, u)
        moved = UNICYCLE.step(p, u, noise)
        moved[..., 2] = nominal[2] + wrap_angle(moved[..., 2] - nominal[2])
        return moved

    np.testing.assert_allclose(f1, numerical_jacobian(unwrapped, pose), atol=JACOBIAN_TOLERANCE)
    np.testing.assert_allclose(
        f2,
        numerical_jacobian(lambda d: unwrapped(pose, d), np.zeros(2)),
        atol=JACOBIAN_TOLERANCE,
    )


@given(pose=poses(), data=st.data())
def test_range_bearing_jacobians_equal_finite_differences(pose, data):
    landmarks = data.draw(landmark_layouts(min_landmarks=1, center=pose[:2]))
    h_robot, h_landmark = SENSOR.jacobians(pose, landmarks)
    nominal = SENSOR.observe(pose, landmarks)

    def unwrapped(z):
        z = np.array(z)
        z[..., 1] = nominal[..., 1] + wrap_angle(z[..., 1] - nominal[..., 1])
        return z

    numeric_robot = numerical_jacobian(lambda p: unwrapped(SENSOR.observe(p, landmarks)), pose)
    np.testing.assert_allclose(h_robot, numeric_robot, atol=JACOBIAN_TOLERANCE)
    for i in range(landmarks.shape[0]):

        def one(position, i=i):
            moved = landmarks.copy()
            moved[i] = position
            return unwrapped(SENSOR.observe(pose, moved))[i]

        np.testing.assert_allclose(
            h_landmark[i], numerical_jacobian(one, landmarks[i]), atol=JACOBIAN_TOLERANCE
        )


@given(pose=poses(), data=st.data())
def test_inverse_observation_inverts_and_its_jacobians_equal_finite_differences(pose, data):
    landmarks = data.draw(landmark_layouts(min_landmarks=1, center=pose[:2]))
    z = SENSOR.observe(pose, landmarks)
    np.testing.assert_allclose(SENSOR.inverse(pose, z), landmarks, atol=EXACT_TOLERANCE * 1e3)
    g_robot, g_z = SENSOR.inverse_jacobians(pose, z)
    for i in range(z.shape[0]):
        np.testing.assert_allclose(
            g_robot[i],
            numerical_jacobian(lambda p, i=i: SENSOR.inverse(p, z[i : i + 1])[0], pose),
            atol=JACOBIAN_TOLERANCE,
        )
        np.testing.assert_allclose(
            g_z[i],
            numerical_jacobian(lambda zi: SENSOR.inverse(pose, zi[None])[0], z[i]),
            atol=JACOBIAN_TOLERANCE,
        )


@given(batch=st.lists(poses(), min_size=1, max_size=4), controls=control_sets())
def test_batch_calls_equal_single_calls(batch, controls):
    stacked = np.stack(batch)
    landmarks = np.array([[3.0, 4.0], [-5.0, 1.0], [20.0, -20.0]])
    u = controls[np.arange(len(batch)) % controls.shape[0]]
    next_batch = UNICYCLE.step(stacked, u)
    f1_batch, f2_batch = UNICYCLE.jacobians(stacked, u)
    z_batch = SENSOR.observe(stacked, landmarks)
    hr_batch, hl_batch = SENSOR.jacobians(stacked, landmarks)
    for b, pose in enumerate(batch):
        np.testing.assert_array_equal(next_batch[b], UNICYCLE.step(pose, u[b]))
        f1, f2 = UNICYCLE.jacobians(pose, u[b])
        np.testing.assert_array_equal(f1_batch[b], f1)
        np.testing.assert_array_equal(f2_batch[b], f2)
        np.testing.assert_array_equal(z_batch[b], SENSOR.observe(pose, landmarks))
        hr, hl = SENSOR.jacobians(pose, landmarks)
        np.testing.assert_array_equal(hr_batch[b], hr)
        np.testing.assert_array_equal(hl_batch[b], hl)


@given(angle=st.floats(-100.0, 100.0))
def test_wrap_angle_lands_in_half_open_interval(angle):
    wrapped = float(wrap_angle(angle))
    assert -math.pi < wrapped <= math.pi
    assert math.isclose(math.cos(wrapped), math.cos(angle), abs_tol=1e-9)
    assert math.isclose(math.sin(wrapped), math.sin(angle), abs_tol=1e-9)


def test_bearing_convention_and_wrapping():
    pose = np.array([0.0, 0.0, math.pi - 0.1])
    z = SENSOR.observe(pose, np.array([[-1.0, -0.2]]))[0]
    assert z[1] == pytest.approx(wrap_angle(math.atan2(-0.2, -1.0) - pose[2]))
    assert -math.pi < z[1] <= math.pi
    residual = SENSOR.residual(np.array([[1.0, math.pi - 0.01]]), np.array([[1.0, -math.pi + 0.01]]))
    assert residual[0, 1] == pytest.approx(-0.02)


def test_visibility_respects_range_and_field_of_view():
    sensor = get_sensor_model(
        "range_bearing", noise_std=[0.5, 0.02], max_range=5.0, field_of_view=math.pi / 2
    )
    pose = np.array([0.0, 0.0, 0.0])
    landmarks = np.array([[3.0, 0.5], [6.0, 0.0], [-3.0, 0.0], [2.0, 2.1], [2.0, 1.9]])
    np.testing.assert_array_equal(sensor.visible(pose, landmarks), [True, False, False, False, True])
    assert SENSOR.visible(pose, landmarks).all()


@given(pose=poses(), data=st.data())
def test_visibility_is_consistent_with_the_inverse_observation(pose, data):
    sensor = get_sensor_model("range_bearing", noise_std=[0.5, 0.02], max_range=8.0, field_of_view=2.0)
    landmarks = data.draw(landmark_layouts(min_landmarks=1, center=pose[:2]))
    seen = sensor.visible(pose, landmarks)
    z = sensor.observe(pose, landmarks)
    recovered = sensor.inverse(pose, z)
    np.testing.assert_array_equal(sensor.visible(pose, recovered), seen)


@pytest.mark.parametrize(
    ("kind", "options", "message"),
    [
        ("unicycle", {"dt": -1.0}, "dt must be positive"),
        ("unicycle", {"noise_std": [0.1, -0.1]}, "noise_std must be non-negative"),
        ("unicycle", {"noise_std": [0.1]}, "noise_std must have shape (2)"),
        ("unicycle", {"dt": "fast"}, "dt must be a number"),
        ("range_bearing", {"noise_std": [0.0, 0.1]}, "noise_std must be positive"),
        ("range_bearing", {"max_range": 0}, "max_range must be positive"),
        ("range_bearing", {"field_of_view": float("nan")}, "field_of_view must be finite"),
    ],
)
def test_bad_model_options_are_rejected_by_name(kind, options, message):
    factory = get_motion_model if kind == "unicycle" else get_sensor_model
    with pytest.raises(ConfigurationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        factory(kind, **options)
