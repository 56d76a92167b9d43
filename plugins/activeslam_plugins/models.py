"""Built-in models: the unicycle of eq. (18), odometry increments, Bailey and Nieto's steered
bicycle and the range-bearing sensor (20)."""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

from activeslam import hookimpl
from activeslam.errors import ConfigurationError
from activeslam.models import Array, wrap_angle
from activeslam.options import Configurable, Option
from activeslam.specs import MotionModelSpec, SensorModelSpec

MAX_DT = 1e3
"""Longest sampling time [s]; far longer ones overflow the motion model."""
MIN_NOISE_STD = 1e-6
"""Smallest sensor standard deviation (range [m], bearing [rad]); smaller ones (1e-10) made
the compiled EKF update divide by zero."""
MAX_SENSOR_NOISE_STD = 1e6
"""Largest sensor standard deviation (range [m], bearing [rad]); 1e8 made the compiled
look-ahead divide by zero."""
MAX_CLUTTER_RATE = 50.0
"""Largest mean number of false alarms per step: each alarm far from the map joins it under
unknown association, and 1000 a step took 30 s and 600 MB for one step of a small world."""
MAX_MOTION_NOISE_STD = 1e3
"""Largest motion standard deviation (speed [m/s], turn rate [rad/s]); 1e6 made the filter's
solve ill-conditioned and 1e9 the compiled look-ahead divide by zero."""


def independent_noise(default: tuple[float, ...], doc: str) -> Option:
    """The declaration of a motion model's ``noise_std``: one standard deviation per noise
    coordinate (as many as ``default`` has), each from 0 to ``MAX_MOTION_NOISE_STD``."""
    return Option(
        "array", default, doc, shape=(len(default),), nonnegative=True, magnitude=MAX_MOTION_NOISE_STD
    )


def diagonal_covariance(std: Array) -> Array:
    """``diag(std²)``, read-only."""
    cov = np.diag(std**2)
    cov.flags.writeable = False
    return cov


class Unicycle(Configurable):
    """Rotate-then-translate unicycle, eq. (18): ``u = [v, γ]``, noise ``[δv, δγ]``.

    ``x' = x + (v+δv) T cos(φ + (γ+δγ) T)``, likewise ``y'`` with ``sin``, and
    ``φ' = φ + (γ+δγ) T``.
    """

    name = "unicycle"
    control_dim = 2
    noise_dim = 2
    dt = Option("number", 1.0, "Sampling time T [s].", positive=True, maximum=MAX_DT)
    noise_std = independent_noise(
        (0.1, 0.05), "Standard deviations [σ_v, σ_γ] of the speed [m/s] and turn-rate [rad/s] noise."
    )

    def __post_init__(self) -> None:
        self._noise_cov = diagonal_covariance(self.noise_std)

    @property
    def noise_cov(self) -> Array:
        """``Σ = diag(σ_v², σ_γ²)``."""
        return self._noise_cov

    def step(self, pose: Array, control: Array, noise: Array | None = None) -> Array:
        """Next pose, heading wrapped."""
        u = np.asarray(control, dtype=float)
        if noise is not None:
            u = u + noise
        pose = np.asarray(pose, dtype=float)
        dt = self.dt
        heading = pose[..., 2] + u[..., 1] * dt
        distance = u[..., 0] * dt
        # filled column by column (not stacked): the same numbers, fewer temporaries, on the
        # few poses of a filter step as on the engine's thousands
        moved = np.empty((*heading.shape, 3))
        moved[..., 0] = pose[..., 0] + distance * np.cos(heading)
        moved[..., 1] = pose[..., 1] + distance * np.sin(heading)
        moved[..., 2] = wrap_angle(heading)
        return moved

    def jacobians(self, pose: Array, control: Array) -> tuple[Array, Array]:
        """``F1 = ∂f/∂pose`` and ``F2 = ∂f/∂[δv, δγ]`` at zero noise."""
        pose = np.asarray(pose, dtype=float)
        u = np.asarray(control, dtype=float)
        dt = self.dt
        heading = pose[..., 2] + u[..., 1] * dt
        distance = u[..., 0] * dt
        cos, sin = np.cos(heading), np.sin(heading)
        shape = heading.shape  # the pose's and the control's leading axes, broadcast
        # the identity and the constants set once, each other entry computed into its place
        f1 = np.zeros((*shape, 3, 3))
        f1.reshape(-1, 9)[:, ::4] = 1.0
        np.multiply(-distance, sin, out=f1[..., 0, 2])
        np.multiply(distance, cos, out=f1[..., 1, 2])
        f2 = np.zeros((*shape, 3, 2))
        np.multiply(dt, cos, out=f2[..., 0, 0])
        np.multiply(dt, sin, out=f2[..., 1, 0])
        np.multiply(-distance * dt, sin, out=f2[..., 0, 1])
        np.multiply(distance * dt, cos, out=f2[..., 1, 1])
        f2[..., 2, 1] = dt
        return f1, f2


class Odometry(Configurable):
    """Pose increments in the robot frame: ``u = [Δx, Δy, Δθ]``, additive noise ``[δx, δy, δθ]``.

    With ``d = u + δ``: ``x' = x + cos φ·d_x − sin φ·d_y``, ``y' = y + sin φ·d_x + cos φ·d_y``,
    ``φ' = φ + d_θ``: the odometry motion model of the RIEKF active-SLAM setting, whose noise
    is given per coordinate of the increment rather than on speed and turn rate.
    """

    name = "odometry"
    control_dim = 3
    noise_dim = 3
    noise_std = independent_noise(
        (0.03, 0.03, 0.02), "Standard deviations [σ_x, σ_y, σ_θ] of the increment's noise [m, m, rad]."
    )

    def __post_init__(self) -> None:
        self._noise_cov = diagonal_covariance(self.noise_std)

    @property
    def noise_cov(self) -> Array:
        """``Σ = diag(σ_x², σ_y², σ_θ²)``."""
        return self._noise_cov

    def step(self, pose: Array, control: Array, noise: Array | None = None) -> Array:
        """Next pose, heading wrapped."""
        d = np.asarray(control, dtype=float)
        if noise is not None:
            d = d + noise
        pose = np.asarray(pose, dtype=float)
        cos, sin = np.cos(pose[..., 2]), np.sin(pose[..., 2])
        return np.stack(
            [
                pose[..., 0] + cos * d[..., 0] - sin * d[..., 1],
                pose[..., 1] + sin * d[..., 0] + cos * d[..., 1],
                wrap_angle(pose[..., 2] + d[..., 2]),
            ],
            axis=-1,
        )

    def jacobians(self, pose: Array, control: Array) -> tuple[Array, Array]:
        """``F1 = ∂f/∂pose`` and ``F2 = ∂f/∂[δx, δy, δθ]`` (the increment's rotation) at zero noise."""
        pose = np.asarray(pose, dtype=float)
        d = np.asarray(control, dtype=float)
        shape = np.broadcast_shapes(pose.shape[:-1], d.shape[:-1])
        cos = np.broadcast_to(np.cos(pose[..., 2]), shape)
        sin = np.broadcast_to(np.sin(pose[..., 2]), shape)
        f2 = np.zeros((*shape, 3, 3))
        f2[..., 0, 0] = f2[..., 1, 1] = cos
        f2[..., 0, 1] = -sin
        f2[..., 1, 0] = sin
        f2[..., 2, 2] = 1.0
        f1 = np.zeros((*shape, 3, 3))
        f1[..., 0, 0] = f1[..., 1, 1] = f1[..., 2, 2] = 1.0
        f1[..., 0, 2] = -sin * d[..., 0] - cos * d[..., 1]
        f1[..., 1, 2] = cos * d[..., 0] - sin * d[..., 1]
        return f1, f2


MAX_SUBSTEPS = 1000
"""Most control intervals in one step of the bicycle (its noise has two entries per interval)."""
MIN_WHEELBASE = 1e-2
"""Shortest wheelbase [m] of the bicycle; one of 1e-324 m turned the heading infinite."""


class Bicycle(Configurable):
    """The steered vehicle of Bailey and Nieto's EKF-SLAM simulator: ``u = [V, G]``, speed and
    steering angle, held for one step of ``substeps`` control intervals of ``control_dt``.

    Each interval of length ``h`` moves ``x += (V+δV) h cos(G+δG+φ)``, ``y += (V+δV) h
    sin(G+δG+φ)``, ``φ += (V+δV) h sin(G+δG)/wheelbase`` (his ``vehicle_model.m``), with
    its own noise ``[δV, δG]`` (his ``predict.m`` adds ``Q`` at every interval): the noise
    is ``[δV₀, δG₀, δV₁, δG₁, …]``, ``2·substeps`` entries. One step is what passes
    between two of his observations. ``speed``, ``max_steer`` and ``steer_rate`` are his
    steering controller's (:meth:`steer_towards`); ``step`` does not read them.
    """

    name = "bicycle"
    control_dim = 2
    noise_dim: int
    """``2 · substeps``: a speed and a steering noise per control interval."""
    wheelbase = Option("number", 4.0, "Wheelbase [m].", minimum=MIN_WHEELBASE, maximum=MAX_DT)
    control_dt = Option(
        "number",
        0.025,
        "Time [s] of one control interval; a step lasts substeps of them.",
        positive=True,
        maximum=MAX_DT,
    )
    substeps = Option(
        "integer",
        9,
        "Control intervals in one step (one observation interval).",
        minimum=1,
        maximum=MAX_SUBSTEPS,
    )
    noise_std = independent_noise(
        (0.3, math.radians(3.0)),
        "Standard deviations [σ_V, σ_G] of the speed [m/s] and steering [rad] noise per control interval.",
    )
    speed = Option(
        "number", 3.0, "Speed V [m/s] its steering controller drives at.", positive=True, maximum=MAX_DT
    )
    max_steer = Option(
        "number",
        math.radians(30.0),
        "Largest steering angle [rad] its steering controller applies.",
        positive=True,
        maximum=0.5 * math.pi,
    )
    steer_rate = Option(
        "number",
        math.radians(20.0),
        "Fastest change of the steering angle [rad/s] its controller makes.",
        positive=True,
        maximum=MAX_DT,
    )

    def __post_init__(self) -> None:
        self.noise_dim = 2 * self.substeps
        self._noise_cov = diagonal_covariance(np.tile(self.noise_std, self.substeps))

    @property
    def dt(self) -> float:
        """Time of one step [s]: ``substeps · control_dt``."""
        return float(self.substeps * self.control_dt)

    @property
    def noise_cov(self) -> Array:
        """``Σ = diag(σ_V², σ_G², σ_V², σ_G², …)``, one pair per control interval."""
        return self._noise_cov

    def _intervals(self, pose: Array, control: Array, noise: Array | None) -> tuple[Array, Array, Array]:
        """``(poses, speeds, steers)``: the ``substeps + 1`` poses ``[..., i, 3]`` from ``pose``
        (headings unwrapped), and the speed and steering angle ``[..., i]`` of each interval."""
        pose = np.asarray(pose, dtype=float)
        u = np.asarray(control, dtype=float)
        shape = np.broadcast_shapes(pose.shape[:-1], u.shape[:-1])
        per_interval = np.broadcast_to(u[..., None, :], (*shape, self.substeps, 2))
        if noise is not None:
            d = np.asarray(noise, dtype=float)
            per_interval = per_interval + d.reshape(*d.shape[:-1], self.substeps, 2)
        speeds, steers = per_interval[..., 0], per_interval[..., 1]
        poses = np.empty((*np.broadcast_shapes(shape, speeds.shape[:-1]), self.substeps + 1, 3))
        poses[..., 0, :] = pose
        h = self.control_dt
        for i in range(self.substeps):
            course = poses[..., i, 2] + steers[..., i]
            distance = speeds[..., i] * h
            poses[..., i + 1, 0] = poses[..., i, 0] + distance * np.cos(course)
            poses[..., i + 1, 1] = poses[..., i, 1] + distance * np.sin(course)
            poses[..., i + 1, 2] = poses[..., i, 2] + distance * np.sin(steers[..., i]) / self.wheelbase
        return poses, speeds, steers

    def step(self, pose: Array, control: Array, noise: Array | None = None) -> Array:
        """Next pose after the ``substeps`` intervals, heading wrapped."""
        poses, _, _ = self._intervals(pose, control, noise)
        end = poses[..., -1, :].copy()
        end[..., 2] = wrap_angle(end[..., 2])
        return end

    def jacobians(self, pose: Array, control: Array) -> tuple[Array, Array]:
        """``F1 = ∂f/∂pose`` and ``F2 = ∂f/∂[δV₀, δG₀, …]`` at zero noise: the intervals'
        Jacobians of his ``predict.m`` chained (each interval's ``∂/∂φ`` only adds to the
        heading column, so the chain's is the whole step's displacement)."""
        poses, speeds, steers = self._intervals(pose, control, None)
        shape = poses.shape[:-2]
        h, n = self.control_dt, self.substeps
        displacement = poses[..., -1, :2] - poses[..., 0, :2]
        f1 = np.zeros((*shape, 3, 3))
        f1[..., 0, 0] = f1[..., 1, 1] = f1[..., 2, 2] = 1.0
        f1[..., 0, 2] = -displacement[..., 1]
        f1[..., 1, 2] = displacement[..., 0]
        course = poses[..., :-1, 2] + steers
        cos, sin = np.cos(course), np.sin(course)
        # after interval i, a change of heading moves the end by the rest of the path, turned
        rest = poses[..., -1:, :2] - poses[..., 1:, :2]
        heading_row = np.stack(
            [h * np.sin(steers) / self.wheelbase, speeds * h * np.cos(steers) / self.wheelbase], axis=-1
        )
        f2 = np.zeros((*shape, n, 3, 2))
        f2[..., 0, 0] = h * cos - rest[..., 1] * heading_row[..., 0]
        f2[..., 1, 0] = h * sin + rest[..., 0] * heading_row[..., 0]
        f2[..., 0, 1] = -speeds * h * sin - rest[..., 1] * heading_row[..., 1]
        f2[..., 1, 1] = speeds * h * cos + rest[..., 0] * heading_row[..., 1]
        f2[..., 2, :] = heading_row
        return f1, np.moveaxis(f2, -3, -2).reshape(*shape, 3, 2 * n)

    def steer_towards(self, pose: Array, target: Array, control: Array | None) -> Array:
        """His ``compute_steering.m`` for one step: the steering angle turned from
        ``control``'s (0 at the start, ``None``) towards pointing the wheels at ``target``, by
        at most ``steer_rate · dt``, then held within ±``max_steer``; at ``speed``."""
        steer = 0.0 if control is None else float(control[1])
        bearing = math.atan2(target[1] - pose[1], target[0] - pose[0])
        change = float(wrap_angle(bearing - pose[2] - steer))
        largest = self.steer_rate * self.dt
        steer += math.copysign(min(abs(change), largest), change)
        return np.array([self.speed, math.copysign(min(abs(steer), self.max_steer), steer)])

    def steering_box(self) -> tuple[Array, Array]:
        """``[speed, −max_steer]`` to ``[speed, max_steer]``: what :meth:`steer_towards` chooses from."""
        return np.array([self.speed, -self.max_steer]), np.array([self.speed, self.max_steer])


class RangeBearing(Configurable):
    """Range and bearing to each landmark, eq. (20), with optional range and field of view.

    Bearing is ``atan2(dy, dx) − φ`` wrapped to (−π, π]; ``R = diag(σ_r², σ_θ²)``.
    """

    name = "range_bearing"
    obs_dim = 2
    noise_std = Option(
        "array",
        (0.2, 0.02),
        "Standard deviations [σ_r, σ_θ] of range [m] and bearing [rad].",
        shape=(2,),
        positive=True,
        magnitude=MAX_SENSOR_NOISE_STD,
        minimum=MIN_NOISE_STD,
    )
    max_range = Option(
        "number", None, "Landmarks farther than this [m] are not seen; unset: no limit.", positive=True
    )
    field_of_view = Option(
        "number",
        None,
        "Full angle [rad] of the sensor's view, centred on the heading; unset: all around.",
        positive=True,
        maximum=2.0 * math.pi,
    )
    min_range = Option(
        "number",
        None,
        "Landmarks nearer than this [m] are not seen (below max_range); unset: none.",
        positive=True,
    )

    clutter_rate = Option(
        "number",
        0.0,
        "Mean number of false alarms per step (Poisson), uniform in range and bearing within the "
        "view; needs max_range.",
        minimum=0.0,
        maximum=MAX_CLUTTER_RATE,
    )
    detection_probability = Option(
        "number",
        1.0,
        "Probability that a landmark in view is reported at all (1: always).",
        minimum=0.0,
        maximum=1.0,
    )

    def __post_init__(self) -> None:
        if self.min_range is not None and self.max_range is not None and self.min_range >= self.max_range:
            raise ConfigurationError(
                f"min_range must be below max_range ({self.max_range:g} m), got {self.min_range!r}"
            )
        if self.clutter_rate > 0.0 and self.max_range is None:
            raise ConfigurationError(
                f"clutter_rate {self.clutter_rate:g} needs max_range: false alarms are uniform within it"
            )
        self._noise_cov = diagonal_covariance(self.noise_std)

    @property
    def noise_cov(self) -> Array:
        """``R = diag(σ_r², σ_θ²)`` of one landmark."""
        return self._noise_cov

    @staticmethod
    def _offsets(pose: Array, landmarks: Array) -> tuple[Array, Array, Array]:
        pose = np.asarray(pose, dtype=float)[..., None, :]
        landmarks = np.asarray(landmarks, dtype=float)
        dx = landmarks[..., 0] - pose[..., 0]
        dy = landmarks[..., 1] - pose[..., 1]
        return dx, dy, pose[..., 2]

    def observe(self, pose: Array, landmarks: Array) -> Array:
        """``[r, θ]`` of each landmark."""
        dx, dy, heading = self._offsets(pose, landmarks)
        z = np.empty((*dx.shape, 2))
        z[..., 0] = np.hypot(dx, dy)
        z[..., 1] = wrap_angle(np.arctan2(dy, dx) - heading)
        return z

    def jacobians(self, pose: Array, landmarks: Array) -> tuple[Array, Array]:
        """``∂z/∂pose`` and ``∂z/∂landmark`` per landmark."""
        dx, dy, _ = self._offsets(pose, landmarks)
        q = dx**2 + dy**2
        r = np.sqrt(q)
        # each entry computed straight into its place (``out``): no temporary to copy in
        h_landmark = np.empty((*dx.shape, 2, 2))
        np.divide(dx, r, out=h_landmark[..., 0, 0])
        np.divide(dy, r, out=h_landmark[..., 0, 1])
        np.divide(-dy, q, out=h_landmark[..., 1, 0])
        np.divide(dx, q, out=h_landmark[..., 1, 1])
        h_robot = np.empty((*dx.shape, 2, 3))
        np.negative(h_landmark, out=h_robot[..., :2])
        h_robot[..., 0, 2] = 0.0
        h_robot[..., 1, 2] = -1.0
        return h_robot, h_landmark

    def visible(self, pose: Array, landmarks: Array) -> NDArray[np.bool_]:
        """Landmarks from ``min_range`` to ``max_range`` and within the field of view (all
        but one at distance 0, when unset)."""
        dx, dy, heading = self._offsets(pose, landmarks)
        distance = np.hypot(dx, dy)
        seen = distance > 0.0
        if self.min_range is not None:
            seen &= distance >= self.min_range
        if self.max_range is not None:
            seen &= distance <= self.max_range
        if self.field_of_view is not None:
            seen &= np.abs(wrap_angle(np.arctan2(dy, dx) - heading)) <= 0.5 * self.field_of_view
        return np.asarray(seen)

    def false_alarms(self, rng: np.random.Generator, count: int) -> Array:
        """``(count, 2)`` false alarms: range uniform from ``min_range`` (or 0) to
        ``max_range``, bearing uniform over the field of view (all around when unset)."""
        if self.max_range is None:
            raise ConfigurationError("false alarms need max_range: they are uniform within it")
        half = math.pi if self.field_of_view is None else 0.5 * self.field_of_view
        draws = rng.random((count, 2))
        nearest = 0.0 if self.min_range is None else self.min_range
        return np.stack(
            [nearest + (self.max_range - nearest) * draws[:, 0], half * (2.0 * draws[:, 1] - 1.0)], axis=-1
        )

    def residual(self, z: Array, z_predicted: Array) -> Array:
        """Difference with the bearing wrapped."""
        difference = np.asarray(z, dtype=float) - np.asarray(z_predicted, dtype=float)
        difference[..., 1] = wrap_angle(difference[..., 1])
        return difference

    def inverse(self, pose: Array, z: Array) -> Array:
        """The landmark at range ``r`` and bearing ``θ`` from ``pose``."""
        pose = np.asarray(pose, dtype=float)[..., None, :]
        z = np.asarray(z, dtype=float)
        angle = pose[..., 2] + z[..., 1]
        return np.stack(
            [pose[..., 0] + z[..., 0] * np.cos(angle), pose[..., 1] + z[..., 0] * np.sin(angle)],
            axis=-1,
        )

    def inverse_jacobians(self, pose: Array, z: Array) -> tuple[Array, Array]:
        """``∂g/∂pose`` and ``∂g/∂z`` of :meth:`inverse`."""
        pose = np.asarray(pose, dtype=float)[..., None, :]
        z = np.asarray(z, dtype=float)
        angle = pose[..., 2] + z[..., 1]
        cos, sin = np.cos(angle), np.sin(angle)
        shape = np.broadcast_shapes(pose.shape[:-1], z.shape[:-1])
        g_robot = np.zeros((*shape, 2, 3))
        g_robot[..., 0, 0] = g_robot[..., 1, 1] = 1.0
        g_robot[..., 0, 2] = -z[..., 0] * sin
        g_robot[..., 1, 2] = z[..., 0] * cos
        g_z = np.empty((*shape, 2, 2))
        g_z[..., 0, 0] = cos
        g_z[..., 1, 0] = sin
        g_z[..., 0, 1] = -z[..., 0] * sin
        g_z[..., 1, 1] = z[..., 0] * cos
        return g_robot, g_z


@hookimpl
def activeslam_register_motion_models() -> list[MotionModelSpec]:
    """The unicycle of eq. (18), odometry increments in the robot frame and Bailey's bicycle."""
    return [
        MotionModelSpec("unicycle", Unicycle, "unicycle of eq. (18): u = [v, γ], noise on v, γ"),
        MotionModelSpec(
            "odometry", Odometry, "pose increments in the robot frame: u = [Δx, Δy, Δθ], additive noise"
        ),
        MotionModelSpec(
            "bicycle",
            Bicycle,
            "Bailey and Nieto's steered vehicle: u = [V, G], speed and steering angle, held over substeps",
        ),
    ]


@hookimpl
def activeslam_register_sensor_models() -> list[SensorModelSpec]:
    """The range-bearing sensor of eq. (20)."""
    return [
        SensorModelSpec(
            "range_bearing",
            RangeBearing,
            "range and bearing per landmark, eq. (20); optional max_range, min_range, field_of_view, "
            "false alarms and missed detections",
        )
    ]
