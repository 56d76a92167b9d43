"""The built-in models: the protocols, angle wrapping, the bearing convention, visibility, options.

Jacobians, batches, the inverse observation and visibility against it are the conformance
kit's checks, run on these models in ``tests/conformance``.
"""

from __future__ import annotations

import math
import tomllib

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from activeslam import (
    ConfigurationError,
    get_motion_model,
    get_objective,
    get_planner,
    get_sensor_model,
    simulate,
)
from activeslam.geometry import ARRIVAL_WITHOUT_RANGE, NOMINAL_RANGE, arrival_distance, range_or_nominal
from activeslam.lookahead import LookaheadEngine
from activeslam.models import (
    FieldOfViewSensor,
    MotionModel,
    RangeLimitedSensor,
    SensorModel,
    field_of_view_of,
    max_range_of,
    wrap_angle,
)
from activeslam.scenario import scenario_from_tables
from test_scenario import GOOD

UNICYCLE = get_motion_model("unicycle", dt=0.7, noise_std=[0.1, 0.05])
SENSOR = get_sensor_model("range_bearing", noise_std=[0.5, 0.02])


def test_built_in_models_satisfy_the_protocols():
    assert isinstance(UNICYCLE, MotionModel)
    assert isinstance(SENSOR, SensorModel)


@given(angle=st.floats(-100.0, 100.0))
def test_wrap_angle_lands_in_half_open_interval(angle):
    wrapped = float(wrap_angle(angle))
    assert -math.pi < wrapped <= math.pi
    assert math.isclose(math.cos(wrapped), math.cos(angle), abs_tol=1e-9)
    assert math.isclose(math.sin(wrapped), math.sin(angle), abs_tol=1e-9)


@pytest.mark.parametrize("ulps", range(-4, 5))
@pytest.mark.parametrize("odd", [-3, -1, 1, 3])
def test_wrap_angle_near_an_odd_multiple_of_pi_stays_in_half_open_interval(odd, ulps):
    """Every angle within four ulps of ±π and ±3π, where rounding decides (π + 1 ulp once gave −π)."""
    angle = odd * math.pi + ulps * math.ulp(odd * math.pi)
    assert -math.pi < float(wrap_angle(angle)) <= math.pi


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


def test_visibility_respects_a_minimum_range():
    sensor = get_sensor_model("range_bearing", noise_std=[0.5, 0.02], min_range=1.0, max_range=5.0)
    pose = np.array([0.0, 0.0, 0.0])
    landmarks = np.array([[0.5, 0.5], [1.0, 0.0], [0.0, -0.99], [4.0, 3.0], [4.0, 3.1]])
    np.testing.assert_array_equal(sensor.visible(pose, landmarks), [False, True, False, True, False])
    assert get_sensor_model("range_bearing").min_range is None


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
        ("range_bearing", {"min_range": 0.0}, "min_range must be positive"),
        ("range_bearing", {"min_range": 8.0, "max_range": 8.0}, "min_range must be below max_range (8 m)"),
    ],
)
def test_bad_model_options_are_rejected_by_name(kind, options, message):
    factory = get_motion_model if kind == "unicycle" else get_sensor_model
    with pytest.raises(ConfigurationError, match=message.replace("(", r"\(").replace(")", r"\)")):
        factory(kind, **options)


ODOMETRY = get_motion_model("odometry", noise_std=[0.03, 0.03, 0.02])


def test_odometry_adds_the_increment_in_the_robot_frame():
    pose = np.array([1.0, 2.0, math.pi / 2])  # facing +y: the robot's x is the world's y
    step = ODOMETRY.step(pose, np.array([1.0, 0.5, 0.1]))
    np.testing.assert_allclose(step, [1.0 - 0.5, 2.0 + 1.0, math.pi / 2 + 0.1], atol=1e-12)
    noisy = ODOMETRY.step(pose, np.array([1.0, 0.5, 0.1]), np.array([0.1, 0.0, -0.1]))
    np.testing.assert_allclose(noisy, [0.5, 3.1, math.pi / 2], atol=1e-12)
    f1, f2 = ODOMETRY.jacobians(pose, np.array([1.0, 0.5, 0.1]))
    # ∂x'/∂φ = −sin φ·Δx − cos φ·Δy = −1, ∂y'/∂φ = cos φ·Δx − sin φ·Δy = −0.5
    np.testing.assert_allclose(f1, [[1.0, 0.0, -1.0], [0.0, 1.0, -0.5], [0.0, 0.0, 1.0]], atol=1e-12)
    np.testing.assert_allclose(f2, [[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]], atol=1e-12)
    np.testing.assert_array_equal(ODOMETRY.noise_cov, np.diag([0.03, 0.03, 0.02]) ** 2)


def test_odometry_options_are_checked_by_name():
    with pytest.raises(ConfigurationError, match=r"noise_std must have shape \(3\)"):
        get_motion_model("odometry", noise_std=[0.1, 0.1])
    with pytest.raises(ConfigurationError, match="noise_std must be non-negative"):
        get_motion_model("odometry", noise_std=[0.1, -0.1, 0.1])


def odometry_scenario():
    """test_scenario's world, driven by odometry increments."""
    tables = tomllib.loads(GOOD)
    tables["motion"] = {"model": "odometry", "noise_std": [0.03, 0.03, 0.02]}
    tables["controls"] = {"set": [[1.0, 0.0, 0.0], [0.9, 0.3, 0.3], [0.9, -0.3, -0.3]]}
    tables["sensor"]["max_range"] = 6.0
    tables["run"] = {"steps": 8}
    return scenario_from_tables(tables)


def test_odometry_runs_in_closed_loop_and_both_engine_backends_agree():
    scenario = odometry_scenario()
    run = simulate(scenario, get_planner("hybrid", horizon=2), seed=3)
    assert run.controls.shape == (8, 3)
    assert run.mapped >= 1
    searches = [
        LookaheadEngine(scenario.problem, get_objective("trace"), backend=backend).search(run.final_belief, 3)
        for backend in ("numpy", "numba")
    ]
    assert searches[0].indices == searches[1].indices
    assert searches[0].objective == pytest.approx(searches[1].objective, rel=1e-9)


def test_the_optional_sensor_capabilities_are_read_through_their_protocols():
    limited = get_sensor_model(
        "range_bearing", noise_std=[0.5, 0.02], max_range=5.0, field_of_view=math.pi / 2
    )
    unlimited = get_sensor_model("range_bearing", noise_std=[0.5, 0.02])
    assert isinstance(limited, RangeLimitedSensor)
    assert isinstance(limited, FieldOfViewSensor)
    assert (max_range_of(limited), field_of_view_of(limited)) == (5.0, math.pi / 2)
    assert (max_range_of(unlimited), field_of_view_of(unlimited)) == (None, None)
    assert (range_or_nominal(limited), range_or_nominal(unlimited)) == (5.0, NOMINAL_RANGE)
    assert (arrival_distance(limited), arrival_distance(unlimited)) == (2.5, ARRIVAL_WITHOUT_RANGE)

    class Bare:  # a plugin's sensor that has neither attribute: unlimited, all around
        pass

    assert not isinstance(Bare(), RangeLimitedSensor)
    assert (max_range_of(Bare()), field_of_view_of(Bare()), range_or_nominal(Bare())) == (
        None,
        None,
        NOMINAL_RANGE,
    )
