"""EKF-SLAM on filterpy's ``ExtendedKalmanFilter`` with an augmented landmark state.

filterpy keeps column vectors and a fixed ``dim_x``; :class:`SlamEKF` keeps the estimate
itself and runs every step on a fresh ``ExtendedKalmanFilter`` of the current size, through
filterpy's public interface only. Its public face is the frozen :class:`Belief`.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from numpy.typing import ArrayLike

from .belief import Belief, landmark_slice
from .errors import ConfigurationError, ControlError, FilterError, ObservationError
from .models import LANDMARK_DIM, ROBOT_DIM, Array, MotionModel, SensorModel, wrap_angle
from .numerics import is_psd, is_symmetric, smallest_eigenvalue
from .options import real_array

ROBOT = slice(0, ROBOT_DIM)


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
    """

    def __init__(self, belief: Belief, motion: MotionModel, sensor: SensorModel) -> None:
        self.motion = motion
        self.sensor = sensor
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

        kf = _MotionModelEKF(self.motion, self._mean, self._cov, dim_z=k * len(slots))
        noise = np.kron(np.eye(len(slots)), sensor.noise_cov)
        try:
            kf.update(z.reshape(-1, 1), jacobian, predicted, R=noise, residual=residual)
        except np.linalg.LinAlgError as exc:
            raise FilterError(
                f"update: the innovation covariance cannot be inverted ({exc}); the filter is unchanged"
            ) from None
        mean = kf.x[:, 0]
        mean[2] = wrap_angle(mean[2])
        return mean, symmetrised(kf.P)
