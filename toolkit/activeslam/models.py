"""Protocols for motion and sensor models, shared by the filter and the look-ahead engine.

Every method is vectorised over leading batch axes: the filter calls it with a batch of
one, the look-ahead engine with thousands of candidate poses at once. A model implements
its math exactly once.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np
from numpy.typing import NDArray

Array = NDArray[np.float64]
"""An array of real numbers: poses, covariances, controls."""
IntArray = NDArray[np.int64]
"""An array of whole numbers: indices into ``U``, counts."""

ROBOT_DIM = 3
"""Robot state ``[x, y, φ]``."""

LANDMARK_DIM = 2
"""Landmark state ``[x, y]``."""


def wrap_angle(angle: NDArray[np.floating] | float) -> Array:
    """Wrap angles to the interval (−π, π]."""
    angles = np.asarray(angle, dtype=float)
    wrapped = np.pi - np.mod(np.pi - angles, 2.0 * np.pi)
    # Just above π, the remainder rounds up to 2π itself, which would give −π. Set in place
    # (``wrapped`` is a fresh array): ``np.where`` costs more than the arithmetic on the few
    # angles of a filter step, and the closed loop wraps several every step.
    if angles.ndim == 0:
        return np.asarray(np.pi if wrapped == -np.pi else wrapped, dtype=float)
    wrapped[wrapped == -np.pi] = np.pi
    return np.asarray(wrapped)


@runtime_checkable
class MotionModel(Protocol):
    """Robot motion ``x_{k+1} = f(x_k, u_k, d)`` (eq. 1) with Gaussian noise ``d ~ N(0, Σ)``."""

    name: str
    control_dim: int
    noise_dim: int

    @property
    def noise_cov(self) -> Array:
        """Σ, the ``(noise_dim, noise_dim)`` covariance of the process noise ``d``."""
        ...

    def step(self, pose: Array, control: Array, noise: Array | None = None) -> Array:
        """Next pose ``f(pose, control, noise)``; heading wrapped. ``noise=None`` means 0.

        Parameters
        ----------
        pose
            ``[..., 3]`` poses ``[x, y, φ]``; leading axes broadcast against ``control``'s.
        control
            ``[..., control_dim]`` controls.
        noise
            ``[..., noise_dim]`` process noise ``d``, or ``None`` for none (the filter's
            prediction and the look-ahead engine).

        Returns
        -------
        Array
            ``[..., 3]`` next poses, headings in (−π, π].
        """
        ...

    def jacobians(self, pose: Array, control: Array) -> tuple[Array, Array]:
        """``(F1[..., 3, 3], F2[..., 3, noise_dim])``: ∂f/∂pose and ∂f/∂d at ``d = 0`` (eq. 6).

        Parameters
        ----------
        pose
            ``[..., 3]`` poses the Jacobians are taken at.
        control
            ``[..., control_dim]`` controls.
        """
        ...


@runtime_checkable
class SensorModel(Protocol):
    """Per-landmark observation ``z = h(pose, landmark) + e`` (eq. 3) with ``e ~ N(0, R)``."""

    name: str
    obs_dim: int

    @property
    def noise_cov(self) -> Array:
        """R, the ``(obs_dim, obs_dim)`` covariance of one landmark's observation."""
        ...

    def observe(self, pose: Array, landmarks: Array) -> Array:
        """``z[..., m, obs_dim]`` of landmarks ``[..., m, 2]`` from ``pose[..., 3]``, noise-free.

        Parameters
        ----------
        pose
            ``[..., 3]`` poses; leading axes broadcast against ``landmarks``'.
        landmarks
            ``[..., m, 2]`` landmark positions.

        Returns
        -------
        Array
            ``h(pose, landmark)`` of every landmark, seen or not (see :meth:`visible`).
        """
        ...

    def jacobians(self, pose: Array, landmarks: Array) -> tuple[Array, Array]:
        """``(H_robot[..., m, obs_dim, 3], H_landmark[..., m, obs_dim, 2])``: ∂h/∂pose and
        ∂h/∂landmark, the blocks of ``H`` (eq. 9)."""
        ...

    def visible(self, pose: Array, landmarks: Array) -> NDArray[np.bool_]:
        """``mask[..., m]``: which landmarks the sensor sees from ``pose``.

        Parameters
        ----------
        pose
            ``[..., 3]`` poses.
        landmarks
            ``[..., m, 2]`` landmark positions.
        """
        ...

    def residual(self, z: Array, z_predicted: Array) -> Array:
        """``z − z_predicted`` with angular components wrapped to (−π, π]."""
        ...

    def inverse(self, pose: Array, z: Array) -> Array:
        """Landmark positions ``[..., m, 2]`` that would produce ``z[..., m, obs_dim]``: how
        a landmark first seen joins the state.

        Parameters
        ----------
        pose
            ``[..., 3]`` poses the observations were made from.
        z
            ``[..., m, obs_dim]`` observations.
        """
        ...

    def inverse_jacobians(self, pose: Array, z: Array) -> tuple[Array, Array]:
        """``(G_robot[..., m, 2, 3], G_z[..., m, 2, obs_dim])`` of :meth:`inverse`."""
        ...


@runtime_checkable
class RangeLimitedSensor(Protocol):
    """Optional capability of a :class:`SensorModel`: it sees no landmark farther than
    ``max_range`` [m] (``None``: unlimited). Planners that scale a length by the range and
    figures that draw the sensor's footprint read it through :func:`max_range_of`."""

    max_range: float | None


@runtime_checkable
class FieldOfViewSensor(Protocol):
    """Optional capability of a :class:`SensorModel`: it sees only within ``field_of_view``
    [rad] centred on the heading (``None``: all around); read through :func:`field_of_view_of`."""

    field_of_view: float | None


@runtime_checkable
class ClutteredSensor(Protocol):
    """Optional capability of a :class:`SensorModel`: it misses a landmark it could see
    with probability ``1 − detection_probability`` and reports false alarms, a Poisson
    number of mean ``clutter_rate`` per step, drawn by :meth:`false_alarms`. The closed
    loop reads it through :func:`clutter_of`; the defaults (0 and 1) draw nothing."""

    clutter_rate: float
    detection_probability: float

    def false_alarms(self, rng: np.random.Generator, count: int) -> Array:
        """``(count, obs_dim)`` measurements of nothing, uniform over what the sensor can report."""
        ...


def clutter_of(sensor: SensorModel) -> tuple[float, float]:
    """``(clutter_rate, detection_probability)`` of the sensor (:class:`ClutteredSensor`),
    ``(0, 1)`` for one that has neither: no false alarm, every visible landmark seen."""
    if isinstance(sensor, ClutteredSensor):
        return float(sensor.clutter_rate), float(sensor.detection_probability)
    return 0.0, 1.0


def max_range_of(sensor: SensorModel) -> float | None:
    """The sensor's ``max_range`` [m] (:class:`RangeLimitedSensor`), or ``None`` for a
    sensor that has none (unlimited)."""
    if isinstance(sensor, RangeLimitedSensor) and sensor.max_range is not None:
        return float(sensor.max_range)
    return None


def field_of_view_of(sensor: SensorModel) -> float | None:
    """The sensor's ``field_of_view`` [rad] (:class:`FieldOfViewSensor`), or ``None`` for a
    sensor that sees all around."""
    if isinstance(sensor, FieldOfViewSensor) and sensor.field_of_view is not None:
        return float(sensor.field_of_view)
    return None


@runtime_checkable
class SampledMotion(Protocol):
    """Optional capability of a :class:`MotionModel`: one step lasts ``dt`` [s]. What a
    run's trajectory files stamp their poses with reads it through :func:`sample_time_of`."""

    dt: float


@runtime_checkable
class SteeredMotion(Protocol):
    """Optional capability of a :class:`MotionModel`: the vehicle has its own steering
    controller, which turns a point to head for into the next control (Bailey and Nieto's
    ``compute_steering.m`` for their bicycle). Route followers steer with it where the
    model has one."""

    def steer_towards(self, pose: Array, target: Array, control: Array | None) -> Array:
        """The ``(control_dim,)`` control to apply next from ``pose`` (``[x, y, φ]``) to head
        for ``target`` (``[x, y]``), after ``control`` was applied last (``None`` at the
        start of a run)."""
        ...

    def steering_box(self) -> tuple[Array, Array]:
        """``(lower, upper)``: the corners of the box that every control of
        :meth:`steer_towards` lies in, for a planner to check against the problem's box of
        controls before a run."""
        ...


DEFAULT_SAMPLE_TIME = 1.0
"""The time of one step [s] of a motion model that states none (one that moves by
increments, say): a trajectory then counts its time in steps."""


def sample_time_of(motion: MotionModel) -> float:
    """The motion model's ``dt`` [s] (:class:`SampledMotion`), or
    :data:`DEFAULT_SAMPLE_TIME` for a model that has none."""
    if isinstance(motion, SampledMotion):
        return float(motion.dt)
    return DEFAULT_SAMPLE_TIME
