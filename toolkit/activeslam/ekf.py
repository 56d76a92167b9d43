"""EKF-SLAM on filterpy's ``ExtendedKalmanFilter`` with an augmented landmark state.

filterpy keeps column vectors and a fixed ``dim_x``; :class:`SlamEKF` keeps the estimate
itself and runs every step on a fresh ``ExtendedKalmanFilter`` of the current size, through
filterpy's public interface only. Its public face is the frozen :class:`Belief`.

The measurement update is one of :data:`UPDATES` (``[filter] update`` of a scenario): the
standard EKF's by default, or an iterated one, in the state's own coordinates or in the
right-invariant error coordinates of the invariant EKF, which stays consistent on long runs
(``docs/consistency.md``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from numpy.typing import ArrayLike

from .belief import Belief, landmark_slice
from .errors import ConfigurationError, ControlError, FilterError, ObservationError
from .models import LANDMARK_DIM, ROBOT_DIM, Array, MotionModel, SensorModel, wrap_angle
from .numerics import is_psd, is_symmetric, smallest_eigenvalue
from .options import integer, real_array

ROBOT = slice(0, ROBOT_DIM)

UPDATES = ("standard", "iterated", "invariant")
"""The measurement updates of :class:`SlamEKF`:

- ``standard``: filterpy's EKF update, linearised once at the prediction (the default);
- ``iterated``: the iterated EKF (Gauss–Newton on the update, as Bailey's
  ``KF_IEKF_update.m``), re-linearised at each iterate;
- ``invariant``: the same iterations on the right-invariant error of the invariant EKF
  (Barrau and Bonnabel): the pose and the landmarks as one element of ``SE_{1+m}(2)``, the
  correction applied by its exponential and the covariance carried to the new estimate.
"""
DEFAULT_UPDATE = "standard"
DEFAULT_ITERATIONS = 5
"""Linearisations of an iterated update (``[filter] iterations``)."""
MAX_ITERATIONS = 100


def checked_update(field: str, value: Any) -> str:
    """``value`` if it is one of :data:`UPDATES`, else a :class:`ConfigurationError` naming ``field``."""
    if not isinstance(value, str) or value not in UPDATES:
        raise ConfigurationError(f"{field} must be one of {', '.join(map(repr, UPDATES))}, got {value!r}")
    return value


@dataclass(frozen=True)
class FilterSettings:
    """How :class:`SlamEKF` updates: ``update`` (:data:`UPDATES`) and, for an iterated one,
    its ``iterations`` (1 to :data:`MAX_ITERATIONS`); :class:`ConfigurationError` naming
    the field otherwise."""

    update: str = DEFAULT_UPDATE
    iterations: int = DEFAULT_ITERATIONS

    def __post_init__(self) -> None:
        checked_update("update", self.update)
        integer("iterations", self.iterations, minimum=1, maximum=MAX_ITERATIONS)


def symmetrised(matrix: Array) -> Array:
    """``(A + Aᵀ) / 2``: removes the round-off asymmetry of a covariance update."""
    return 0.5 * (matrix + matrix.T)


def checked_estimate(step: str, mean: Array, cov: Array, *, eigenvalues: bool = True) -> tuple[Array, Array]:
    """``(mean, cov)`` if it is a valid estimate, else :class:`FilterError` naming ``step``.

    ``eigenvalues=False`` checks finiteness alone: enough after a prediction, whose
    ``F P Fᵀ + Q`` of a valid ``P`` is symmetric and positive semi-definite unless it overflows.
    """
    if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))):
        raise FilterError(f"{step} would make the estimate not finite; the filter is unchanged")
    if not eigenvalues:
        return mean, cov
    if not is_symmetric(cov):
        raise FilterError(f"{step} would make the covariance not symmetric; the filter is unchanged")
    if not is_psd(cov):
        raise FilterError(
            f"{step} would make the covariance not positive semi-definite (smallest eigenvalue "
            f"{smallest_eigenvalue(cov):.3g}); the filter is unchanged"
        )
    return mean, cov


def observation_matrix(
    sensor: SensorModel, pose: Array, landmarks: Array, slots: list[int], num_states: int
) -> Array:
    """Full ``H`` (``len(slots)·k × n``) of observing the landmarks in ``slots``."""
    h_robot, h_landmark = sensor.jacobians(pose, landmarks)
    k = sensor.obs_dim
    full = np.zeros((k * len(slots), num_states))
    for row, slot in enumerate(slots):
        rows = slice(k * row, k * (row + 1))
        full[rows, ROBOT] = h_robot[row]
        full[rows, landmark_slice(slot)] = h_landmark[row]
    return full


def augmented(mean: Array, cov: Array, sensor: SensorModel, z: Array) -> tuple[Array, Array]:
    """Mean and covariance with one landmark appended from its first observation ``z``.

    Standard augmentation: the landmark is the inverse observation ``g(x_r, z)`` and its
    cross-covariances are ``G_r P_r·``; the existing blocks are unchanged.
    """
    pose = mean[ROBOT]
    position = sensor.inverse(pose, z[None, :])[0]
    g_robot, g_z = (g[0] for g in sensor.inverse_jacobians(pose, z[None, :]))
    cross = g_robot @ cov[ROBOT, :]
    block = g_robot @ cov[ROBOT, ROBOT] @ g_robot.T + g_z @ sensor.noise_cov @ g_z.T
    n = mean.shape[0]
    new_cov = np.empty((n + LANDMARK_DIM, n + LANDMARK_DIM))
    new_cov[:n, :n] = cov
    new_cov[n:, :n] = cross
    new_cov[:n, n:] = cross.T
    new_cov[n:, n:] = symmetrised(block)
    return np.concatenate([mean, position]), new_cov


def invariant_frame(mean: Array) -> Array:
    """``T`` (``M × M``) with ``e ≈ T ξ``: the standard error ``e = x̂ − x`` of the
    right-invariant error ``ξ`` of ``SE_{1+m}(2)`` at the estimate ``mean``, to first order.

    ``ξ`` has the heading error and, for the robot's and every landmark's position ``p``,
    ``e_p − J p̂ e_φ`` (``J`` the rotation by 90°), so ``T`` is the identity plus ``J p̂`` in
    the heading column; its inverse is ``invariant_frame(-mean)``.
    """
    n = mean.shape[0]
    frame = np.eye(n)
    xs = np.r_[0, np.arange(ROBOT_DIM, n, LANDMARK_DIM)]
    frame[xs, 2] = -mean[xs + 1]
    frame[xs + 1, 2] = mean[xs]
    return frame


def invariant_retraction(mean: Array, xi: Array) -> Array:
    """``exp(ξ) · x̂`` in ``SE_{1+m}(2)``: the heading moved by ``ξ_φ``, every position
    ``p`` to ``R(ξ_φ) p + V(ξ_φ) ξ_p`` (``V`` the left Jacobian of ``SO(2)``)."""
    n = mean.shape[0]
    xs = np.r_[0, np.arange(ROBOT_DIM, n, LANDMARK_DIM)]
    angle = float(xi[2])
    cos, sin = np.cos(angle), np.sin(angle)
    # V(θ) = [[a, −b], [b, a]] with a = sin θ / θ, b = (1 − cos θ) / θ; their limits at θ = 0.
    a, b = (sin / angle, (1.0 - cos) / angle) if abs(angle) > SMALL_ANGLE else (1.0, angle / 2.0)
    px, py, dx, dy = mean[xs], mean[xs + 1], xi[xs], xi[xs + 1]
    moved = mean.copy()
    moved[xs] = cos * px - sin * py + a * dx - b * dy
    moved[xs + 1] = sin * px + cos * py + b * dx + a * dy
    moved[2] = mean[2] + angle
    return moved


SMALL_ANGLE = 1e-9
"""Below this heading correction [rad], :func:`invariant_retraction` uses ``V``'s limit."""


def additive_frame(mean: Array) -> Array:
    """The identity: the iterated EKF's error is the standard one."""
    return np.eye(mean.shape[0])


def additive_retraction(mean: Array, xi: Array) -> Array:
    """``x̂ + ξ``."""
    return mean + xi


COORDINATES: dict[str, tuple[Callable[[Array], Array], Callable[[Array, Array], Array]]] = {
    "iterated": (additive_frame, additive_retraction),
    "invariant": (invariant_frame, invariant_retraction),
}
"""The error coordinates of each iterated update: the frame ``T`` at an estimate and the
retraction that applies a correction."""


class _MotionModelEKF(ExtendedKalmanFilter):
    """filterpy's EKF holding ``mean`` and ``cov``, its state prediction the motion model's.

    ``predict_x`` is the method filterpy's documentation says to override for a nonlinear
    prediction; everything else is filterpy's own.
    """

    x: Array

    def __init__(self, motion: MotionModel, mean: Array, cov: Array, dim_z: int = 0) -> None:
        super().__init__(dim_x=mean.shape[0], dim_z=dim_z)
        self.motion = motion
        self.x = np.array(mean, dtype=float).reshape(-1, 1)
        self.P = np.array(cov, dtype=float)

    def predict_x(self, u: Array) -> None:
        x = self.x[:, 0].copy()
        x[ROBOT] = self.motion.step(x[ROBOT], u)
        self.x = x[:, None]


class SlamEKF:
    """EKF-SLAM whose landmarks join the state when first seen.

    One step is :meth:`predict` with the applied control, then :meth:`update` with
    whatever landmarks were observed: known ones correct the estimate, new ones are added
    from their observation at the updated pose, in ascending id order. Each runs on a fresh
    filterpy filter of the current size and only its finished result replaces the
    estimate, so a step that fails changes nothing.

    ``settings`` chooses the measurement update (:class:`FilterSettings`; by default the
    standard EKF's). The prediction is the standard EKF's in every case: for motion that is
    a displacement in the robot's frame (the unicycle, odometry) it is also the invariant
    EKF's, whose propagation Jacobian in its own coordinates is the identity.
    """

    def __init__(
        self,
        belief: Belief,
        motion: MotionModel,
        sensor: SensorModel,
        settings: FilterSettings | None = None,
    ) -> None:
        self.motion = motion
        self.sensor = sensor
        self.settings = FilterSettings() if settings is None else settings
        self._mean = np.array(belief.mean, dtype=float)
        self._cov = np.array(belief.cov, dtype=float)
        self._landmark_ids = list(belief.landmark_ids)

    @property
    def belief(self) -> Belief:
        """The current estimate as an immutable :class:`Belief`."""
        return Belief(self._mean, self._cov, tuple(self._landmark_ids))

    def predict(self, control: ArrayLike) -> None:
        """Time update with ``control``: eq. (5), ``P ← F1 P F1ᵀ + F2 Σ F2ᵀ``.

        Parameters
        ----------
        control
            The control applied, ``(control_dim,)`` of the motion model.

        Raises
        ------
        ControlError
            If ``control`` has the wrong shape or is not finite; the filter is unchanged.
        FilterError
            If the predicted estimate would not be finite; the filter is unchanged.
        """
        try:
            u = real_array("control", control, (self.motion.control_dim,))
        except ConfigurationError as exc:
            raise ControlError(str(exc)) from None
        n = self._mean.shape[0]
        with np.errstate(all="ignore"):  # an overflow is refused below, not warned about
            f1, f2 = self.motion.jacobians(self._mean[ROBOT], u)
            transition = np.eye(n)
            transition[ROBOT, ROBOT] = f1
            process_noise = np.zeros((n, n))
            process_noise[ROBOT, ROBOT] = f2 @ self.motion.noise_cov @ f2.T
            kf = _MotionModelEKF(self.motion, self._mean, self._cov)
            kf.F = transition
            kf.Q = process_noise
            kf.predict(u=u)
            mean, cov = kf.x[:, 0], symmetrised(kf.P)
        self._mean, self._cov = checked_estimate(
            f"predict with control {u.tolist()}", mean, cov, eigenvalues=False
        )

    def update(self, observations: Mapping[Any, ArrayLike]) -> None:
        """Measurement update with ``{landmark id: z}`` for the landmarks seen this step.

        Known landmarks correct the estimate in one stacked update (eq. 7–9, Joseph form);
        new ones are then added from their observation (state augmentation), in ascending
        id order.

        Parameters
        ----------
        observations
            Landmark id (a non-negative integer) → ``z`` of shape ``(obs_dim,)``; empty
            when nothing is seen.

        Raises
        ------
        ObservationError
            If any entry is malformed (an id that is not a non-negative integer, a ``z`` of
            the wrong shape or not finite); the filter is unchanged.
        FilterError
            If the new estimate would be invalid (not finite, not positive semi-definite);
            the filter is unchanged.
        """
        checked = self._checked(observations)
        known = sorted(
            (self._landmark_ids.index(i), z) for i, z in checked.items() if i in self._landmark_ids
        )
        new = sorted((i, z) for i, z in checked.items() if i not in self._landmark_ids)
        mean, cov = self._mean, self._cov
        with np.errstate(all="ignore"):  # an overflow is refused below, not warned about
            if known:
                mean, cov = self._corrected([slot for slot, _ in known], np.stack([z for _, z in known]))
            for _, z in new:
                mean, cov = augmented(mean, cov, self.sensor, z)
        mean, cov = checked_estimate(f"update with landmarks {sorted(checked)}", mean, cov)
        self._mean, self._cov, self._landmark_ids = mean, cov, self._landmark_ids + [i for i, _ in new]

    def _checked(self, observations: Mapping[Any, ArrayLike]) -> dict[int, Array]:
        """Validated copies of the observations, or :class:`ObservationError`."""
        if not isinstance(observations, Mapping):
            raise ObservationError(
                f"observations must map landmark id to z, got {type(observations).__name__}"
            )
        k = self.sensor.obs_dim
        checked: dict[int, Array] = {}
        for landmark_id, value in observations.items():
            if isinstance(landmark_id, bool) or not isinstance(landmark_id, int | np.integer):
                raise ObservationError(
                    f"landmark id must be an integer, got {landmark_id!r} ({type(landmark_id).__name__})"
                )
            if landmark_id < 0:
                raise ObservationError(f"landmark id must be non-negative, got {landmark_id}")
            try:
                z = np.array(value, dtype=float)
            except (TypeError, ValueError):
                raise ObservationError(
                    f"observation of landmark {landmark_id} is not numeric: {value!r}"
                ) from None
            if z.shape != (k,):
                raise ObservationError(
                    f"observation of landmark {landmark_id} must have shape ({k},), got {z.shape}"
                )
            if not np.all(np.isfinite(z)):
                raise ObservationError(
                    f"observation of landmark {landmark_id} must be finite, got {z.tolist()}"
                )
            checked[int(landmark_id)] = z
        return checked

    def _corrected(self, slots: list[int], z: Array) -> tuple[Array, Array]:
        """Mean and covariance after filterpy's EKF update (Joseph form) with the stacked
        ``z`` of the known landmarks in ``slots``."""
        k = self.sensor.obs_dim
        sensor = self.sensor

        def landmarks(x: Array) -> Array:
            return np.stack([x[landmark_slice(s), 0] for s in slots])

        def jacobian(x: Array) -> Array:
            h = observation_matrix(sensor, x[ROBOT, 0], landmarks(x), slots, x.shape[0])
            broken = [
                self._landmark_ids[s]
                for r, s in enumerate(slots)
                if not np.all(np.isfinite(h[k * r : k * (r + 1)]))
            ]
            if broken:
                raise FilterError(
                    f"update: the observation jacobian of landmarks {broken} is not finite (an estimate "
                    "at the robot's position?); the filter is unchanged"
                )
            return h

        def predicted(x: Array) -> Array:
            return sensor.observe(x[ROBOT, 0], landmarks(x)).reshape(-1, 1)

        def residual(z_column: Array, z_predicted: Array) -> Array:
            return sensor.residual(z_column.reshape(-1, k), z_predicted.reshape(-1, k)).reshape(-1, 1)

        noise = np.asarray(np.kron(np.eye(len(slots)), sensor.noise_cov), dtype=float)
        try:
            if self.settings.update == "standard":
                kf = _MotionModelEKF(self.motion, self._mean, self._cov, dim_z=k * len(slots))
                kf.update(z.reshape(-1, 1), jacobian, predicted, R=noise, residual=residual)
                mean, cov = kf.x[:, 0], kf.P
            else:
                mean, cov = self._iterated(z.reshape(-1, 1), jacobian, predicted, residual, noise)
        except np.linalg.LinAlgError as exc:
            raise FilterError(
                f"update: the innovation covariance cannot be inverted ({exc}); the filter is unchanged"
            ) from None
        mean[2] = wrap_angle(mean[2])
        return mean, symmetrised(cov)

    def _iterated(
        self,
        z: Array,
        jacobian: Callable[[Array], Array],
        predicted: Callable[[Array], Array],
        residual: Callable[[Array, Array], Array],
        noise: Array,
    ) -> tuple[Array, Array]:
        """Mean and covariance after ``iterations`` Gauss–Newton steps of the update in the
        error coordinates of :data:`COORDINATES` (``e ≈ T ξ``, ``x = retract(x̂⁻, ξ)``).

        Each step is one filterpy EKF update of the error ``ξ`` (prior 0, covariance
        ``T⁻¹ P⁻ T⁻ᵀ`` at the prediction) linearised at the current iterate ``x_i``:
        ``H_i = H(x_i) T(x_i)`` and the predicted measurement ``h(x_i) − H_i ξ_i``, so that
        ``ξ_{i+1} = K_i (z − h(x_i) + H_i ξ_i)``. The covariance of the last step is carried
        back to the state's coordinates at the new estimate, ``T(x⁺) P_ξ T(x⁺)ᵀ``. With a
        zero innovation every iterate is the prediction and the result is the standard
        update's (what the look-ahead engine predicts with).
        """
        frame, retract = COORDINATES[self.settings.update]
        prior = self._mean
        down = np.linalg.solve(frame(prior), np.eye(prior.shape[0]))
        error_cov = symmetrised(down @ self._cov @ down.T)
        xi, at = np.zeros(prior.shape[0]), prior.copy()
        for _ in range(self.settings.iterations):
            kf = _MotionModelEKF(self.motion, np.zeros_like(prior), error_cov, dim_z=z.shape[0])
            h_at = jacobian(at[:, None]) @ frame(at)
            z_at = predicted(at[:, None]) - h_at @ xi[:, None]
            kf.update(z, lambda _x, h=h_at: h, lambda _x, zp=z_at: zp, R=noise, residual=residual)
            xi = kf.x[:, 0]
            at = retract(prior, xi)
        lift = frame(at)
        return at, lift @ kf.P @ lift.T
