"""EKF-SLAM on filterpy's ``ExtendedKalmanFilter`` with an augmented landmark state.

filterpy keeps column vectors and a fixed ``dim_x``; :class:`SlamEKF` keeps the estimate
itself and runs every step on one ``ExtendedKalmanFilter`` of the current size, built again
only when landmarks join the state, through filterpy's public interface only. Its public
face is the frozen :class:`Belief`.

The measurement update is one of :data:`UPDATES` (``[filter] update`` of a scenario): the
standard EKF's by default, or an iterated one, in the state's own coordinates or in the
right-invariant error coordinates of the invariant EKF, which stays consistent on long runs
(``docs/consistency.md``).
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter
from numpy.typing import ArrayLike, NDArray
from scipy.linalg import lapack

from .association import DROPPED, NEW, AssociationSettings, associate
from .belief import Belief
from .errors import ConfigurationError, ControlError, FilterError, ObservationError
from .models import LANDMARK_DIM, ROBOT_DIM, Array, IntArray, MotionModel, SensorModel, wrap_angle
from .numerics import PSD_TOLERANCE, is_psd, smallest_eigenvalue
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


def block_diagonal(block: Array, count: int) -> Array:
    """``count`` copies of the square ``block`` on the diagonal, zero elsewhere (as
    ``np.kron(np.eye(count), block)`` of a block without negative entries)."""
    k = block.shape[0]
    full = np.zeros((count, k, count, k))
    full[np.arange(count), :, np.arange(count), :] = block
    return full.reshape(count * k, count * k)


def all_finite(*arrays: Array) -> bool:
    """Whether every entry of ``arrays`` is finite: the sum of their sums is unless one is
    not (or the sum overflows, when the entries are checked one by one). Called under
    ``np.errstate(all="ignore")``: the sum of an infinity and its negative is NaN, as wanted."""
    total = 0.0
    for array in arrays:
        total += float(array.sum())
    return math.isfinite(total) or all(bool(np.isfinite(array).all()) for array in arrays)


def factorises(matrix: Array) -> bool:
    """Whether the Cholesky factorisation of ``matrix`` (finite, symmetric) succeeds: it is
    positive definite. LAPACK's ``potrf`` itself, whose status says so: a third of the
    cost of ``np.linalg.cholesky`` on a filter's covariance, most of which is the error
    handling around the same call."""
    return bool(lapack.dpotrf(matrix, lower=True, clean=False)[1] == 0)


def invalidity(mean: Array, cov: Array, *, definite: bool = True) -> str | None:
    """What makes ``(mean, cov)`` an invalid estimate, or ``None`` if it is valid.

    The checks of the filter's own outputs, cheap enough for every step: finiteness, and
    with ``definite`` a Cholesky factorisation of ``cov`` (positive definite: valid), else
    of ``cov`` lifted by :data:`~activeslam.numerics.PSD_TOLERANCE` of its scale, which
    succeeds only for a covariance that :func:`~activeslam.numerics.is_psd` accepts (up to
    round-off); only when both fail does ``is_psd``'s eigen-decomposition decide. The
    covariance is symmetric by construction (:func:`symmetrised`). ``definite=False``
    checks finiteness alone:
    enough after a prediction, whose ``F P Fᵀ + Q`` of a valid ``P`` is positive
    semi-definite unless it overflows. Called under ``np.errstate(all="ignore")``, as the
    filter's step that made the estimate is (one context a step, not two).
    """
    if not all_finite(mean, cov):
        return "the estimate not finite"
    if not definite or cov.shape[0] == 0 or factorises(cov):
        return None
    lifted = cov.copy()
    lifted.flat[:: cov.shape[0] + 1] += PSD_TOLERANCE * max(float(np.max(np.diagonal(cov))), 1.0)
    if factorises(lifted):
        return None
    if is_psd(cov):
        return None
    return f"the covariance not positive semi-definite (smallest eigenvalue {smallest_eigenvalue(cov):.3g})"


Layout = tuple[NDArray[np.intp], NDArray[np.intp]]
"""Where the landmark blocks of an observation matrix ``H`` go: its rows and columns (:func:`h_layout`)."""


def observation_matrix(
    sensor: SensorModel, pose: Array, landmarks: Array, slots: Sequence[int], num_states: int
) -> Array:
    """Full ``H`` (``len(slots)·k × n``) of observing the landmarks in ``slots``."""
    h_robot, h_landmark = sensor.jacobians(pose, landmarks)
    return observation_matrix_of(h_robot, h_landmark, h_layout(slots, sensor.obs_dim), num_states)


def observation_matrix_of(h_robot: Array, h_landmark: Array, layout: Layout, num_states: int) -> Array:
    """Full ``H`` from the per-landmark blocks ``h_robot`` (``(j, k, 3)``) and
    ``h_landmark`` (``(j, k, 2)``), the latter placed by ``layout`` (:func:`h_layout`)."""
    j, k = h_robot.shape[:2]
    full = np.zeros((k * j, num_states))
    full[:, ROBOT] = h_robot.reshape(k * j, ROBOT_DIM)
    full[layout] = h_landmark
    return full


def h_layout(slots: Sequence[int], obs_dim: int) -> Layout:
    """The rows (``(j, k, 1)``) and columns (``(j, 1, 2)``) of ``H`` that hold the landmark
    blocks of observations of the landmarks in ``slots``: ``H[rows, columns] = h_landmark``."""
    j = len(slots)
    rows = np.arange(obs_dim * j).reshape(j, obs_dim, 1)
    first = ROBOT_DIM + LANDMARK_DIM * np.asarray(slots, dtype=np.intp).reshape(j, 1, 1)
    return rows, first + np.arange(LANDMARK_DIM)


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
    prediction; everything else is filterpy's own. It takes the next pose from
    ``next_pose`` when the caller has it already (set before ``predict``, used once).
    """

    x: Array
    next_pose: Array | None = None

    def __init__(self, motion: MotionModel, mean: Array, cov: Array, dim_z: int = 0) -> None:
        super().__init__(dim_x=mean.shape[0], dim_z=dim_z)
        self.motion = motion
        self.x = np.array(mean, dtype=float).reshape(-1, 1)
        self.P = np.array(cov, dtype=float)

    def predict_x(self, u: Array) -> None:
        x = self.x[:, 0].copy()
        x[ROBOT] = self.motion.step(x[ROBOT], u) if self.next_pose is None else self.next_pose
        self.next_pose = None
        self.x = x[:, None]


class SlamEKF:
    """EKF-SLAM whose landmarks join the state when first seen.

    One step is :meth:`predict` with the applied control, then :meth:`update` with
    whatever landmarks were observed: known ones correct the estimate, new ones are added
    from their observation at the updated pose, in ascending id order. Only a finished,
    checked result replaces the estimate, so a step that fails changes nothing.

    One filterpy ``ExtendedKalmanFilter`` does the filtering, built for the state's size
    and built again only when landmarks join (filterpy fixes ``dim_x`` at construction:
    its identity ``_I`` of the Joseph form is private, so a new size is a new filter). Each
    step hands it the committed estimate (``x``, ``P``) and the step's matrices (``F``,
    ``Q``), its public attributes, and reads back its result; filterpy replaces ``x`` and
    ``P`` rather than writing into them, so the committed arrays stay as they were when a
    step fails. What comes in is checked where it comes in (a :class:`Belief`, the
    arguments of :meth:`predict` and :meth:`update`); the filter's own outputs only for
    finiteness and, after an update, a Cholesky factorisation (:func:`invalidity`).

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
        self._kf: _MotionModelEKF | None = None
        self._transition, self._process_noise = np.eye(0), np.zeros((0, 0))
        self._observed: tuple[tuple[int, ...], Array, Layout] | None = None
        self._belief: Belief | None = None
        self._landmark_ids: tuple[int, ...] = ()
        self._slots: dict[int, int] = {}
        mean, cov = np.array(belief.mean, dtype=float), np.array(belief.cov, dtype=float)
        self._commit(mean, cov, belief.landmark_ids)

    @property
    def belief(self) -> Belief:
        """The current estimate as an immutable :class:`Belief` (one object until the next step)."""
        if self._belief is None:
            self._belief = Belief.trusted(self._mean, self._cov, self._landmark_ids)
        return self._belief

    @property
    def landmark_ids(self) -> tuple[int, ...]:
        """The ids of the landmarks in the state, in slot order (:attr:`belief`'s, without
        building it)."""
        return self._landmark_ids

    def _commit(self, mean: Array, cov: Array, landmark_ids: tuple[int, ...]) -> None:
        """Make ``(mean, cov)`` (the filter's own, fresh arrays) the estimate, read-only."""
        mean.flags.writeable = False
        cov.flags.writeable = False
        self._mean, self._cov, self._belief = mean, cov, None
        if landmark_ids is not self._landmark_ids:
            self._landmark_ids = landmark_ids
            self._slots = {landmark_id: slot for slot, landmark_id in enumerate(landmark_ids)}

    def _filter(self) -> _MotionModelEKF:
        """filterpy's filter of the estimate's size holding the estimate (built anew, with
        the prediction's ``F`` and ``Q`` of that size, when the size changed)."""
        n = self._mean.shape[0]
        if self._kf is None or self._kf.dim_x != n:
            self._kf = _MotionModelEKF(self.motion, self._mean, self._cov)
            self._transition, self._process_noise = np.eye(n), np.zeros((n, n))
        kf = self._kf
        kf.x = self._mean[:, None]
        kf.P = self._cov
        return kf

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
        self.predict_checked(u)

    def predict_checked(self, u: Array, next_pose: Array | None = None) -> None:
        """:meth:`predict` with a control already checked (a row of the problem's ``U`` or
        a point of its box): what the closed loop calls every step, with ``next_pose``
        the motion model's step of the estimated pose when it has it (it steps the truth
        and the estimate in one call)."""
        with np.errstate(all="ignore"):  # an overflow is refused below, not warned about
            f1, f2 = self.motion.jacobians(self._mean[ROBOT], u)
            kf = self._filter()
            kf.next_pose = next_pose
            self._transition[ROBOT, ROBOT] = f1  # the identity elsewhere
            self._process_noise[ROBOT, ROBOT] = f2 @ self.motion.noise_cov @ f2.T  # zero elsewhere
            kf.F, kf.Q = self._transition, self._process_noise
            kf.predict(u=u)
            mean, cov = kf.x[:, 0], symmetrised(kf.P)
            failure = invalidity(mean, cov, definite=False)
        if failure is not None:
            raise FilterError(
                f"predict with control {u.tolist()} would make {failure}; the filter is unchanged"
            )
        self._commit(mean, cov, self._landmark_ids)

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
        ids = sorted(checked)
        z = np.array([checked[i] for i in ids], dtype=float).reshape(len(ids), self.sensor.obs_dim)
        self.update_checked(ids, z)

    def update_checked(self, ids: Sequence[int], z: Array) -> None:
        """:meth:`update` with observations already checked: ``ids`` ascending, distinct
        and non-negative, ``z`` (``(len(ids), obs_dim)``) finite, as the closed loop
        has them from the sensor every step."""
        known = sorted((slot, row) for row, slot in enumerate(map(self._slots.get, ids)) if slot is not None)
        new = [row for row, landmark_id in enumerate(ids) if landmark_id not in self._slots]
        rows = [row for _, row in known]
        self._apply(
            [slot for slot, _ in known],
            # most steps see only mapped landmarks, in slot order: z as it is, not a copy
            z if not new and rows == list(range(len(rows))) else z[rows],
            [ids[row] for row in new],
            z[new] if new else z[:0],
            lambda: f"landmarks {list(ids)}",
        )

    def associate(self, z: ArrayLike, settings: AssociationSettings) -> IntArray:
        """The decision for each of the unlabelled measurements ``z`` (``(n, obs_dim)``, in
        the order received) at the current estimate (:func:`~activeslam.association.associate`):
        the slot of the landmark it matches, :data:`~activeslam.association.NEW` or
        :data:`~activeslam.association.DROPPED`. Changes nothing.

        Raises
        ------
        ObservationError
            If ``z`` is not a finite ``(n, obs_dim)`` array.
        ConfigurationError
            If ``settings`` is no :class:`~activeslam.association.AssociationSettings` of
            ``nearest`` or ``jcbb``.
        """
        if not isinstance(settings, AssociationSettings):
            raise ConfigurationError(f"settings must be AssociationSettings, got {settings!r}")
        return associate(self._mean, self._cov, self.sensor, self._measurements(z), settings)

    def update_associated(self, z: ArrayLike, decisions: ArrayLike, new_ids: Sequence[int]) -> None:
        """The update with unlabelled measurements ``z`` as :meth:`associate` decided: the
        matched ones correct the estimate in one stacked update (a landmark may be matched
        twice), in the order received; the new ones then join the state in that order, as
        the landmarks ``new_ids`` (fresh ids, one per ``NEW``); the dropped ones are unused.

        Raises
        ------
        ObservationError
            If ``z`` is not a finite ``(n, obs_dim)`` array, ``decisions`` not one slot of
            the state, ``NEW`` or ``DROPPED`` per measurement, or ``new_ids`` not one
            distinct non-negative id per ``NEW`` that the state does not hold; the filter
            is unchanged.
        FilterError
            If the new estimate would be invalid; the filter is unchanged.
        """
        z = self._measurements(z)
        decisions = self._decisions(decisions, z.shape[0])
        fresh = [i for i in new_ids if isinstance(i, int | np.integer) and not isinstance(i, bool) and i >= 0]
        count = int(np.count_nonzero(decisions == NEW))
        if (
            len(fresh) != len(new_ids)
            or len(fresh) != count
            or len(set(fresh)) != count
            or any(int(i) in self._slots for i in fresh)
        ):
            raise ObservationError(
                f"new_ids must be {count} distinct non-negative ids that the state does not hold, got "
                f"{list(new_ids)!r}"
            )
        matched = np.flatnonzero(decisions >= 0)
        self._apply(
            decisions[matched].tolist(),
            z[matched],
            [int(i) for i in fresh],
            z[decisions == NEW],
            lambda: f"{matched.shape[0]} matched and {len(new_ids)} new measurements",
        )

    def _measurements(self, z: ArrayLike) -> Array:
        """``z`` as a finite ``(n, obs_dim)`` float array, or :class:`ObservationError`."""
        k = self.sensor.obs_dim
        try:
            array = real_array("z", z, (None, k))
        except ConfigurationError as exc:
            raise ObservationError(f"measurements: {exc}") from None
        return array

    def _decisions(self, decisions: ArrayLike, count: int) -> IntArray:
        """``decisions`` as ``count`` integers, each a slot of the state, ``NEW`` or
        ``DROPPED``, or :class:`ObservationError`."""
        array = np.asarray(decisions)
        slots = len(self._landmark_ids)
        if (
            array.shape != (count,)
            or array.dtype.kind not in "iu"
            or np.any((array < DROPPED) | (array >= slots))
        ):
            raise ObservationError(
                f"decisions must be {count} integers, each a slot 0 to {slots - 1}, NEW ({NEW}) or "
                f"DROPPED ({DROPPED}), got {decisions!r}"
            )
        return array.astype(np.int64)

    def _apply(
        self, slots: list[int], z_known: Array, new_ids: list[int], z_new: Array, what: Callable[[], str]
    ) -> None:
        """Correct the estimate with ``z_known`` of the landmarks in ``slots``, then add the
        landmarks ``new_ids`` from ``z_new``; commit only a valid result (``what`` names
        the update in the error)."""
        mean, cov = self._mean, self._cov
        with np.errstate(all="ignore"):  # an overflow is refused below, not warned about
            if slots:
                mean, cov = self._corrected(slots, z_known)
            for row in range(len(new_ids)):
                mean, cov = augmented(mean, cov, self.sensor, z_new[row])
            if mean is self._mean:  # nothing seen: the estimate stands
                return
            failure = invalidity(mean, cov)
        if failure is not None:
            raise FilterError(f"update with {what()} would make {failure}; the filter is unchanged")
        self._commit(mean, cov, self._landmark_ids + tuple(new_ids))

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
        ``z`` (``(len(slots), k)``) of the known landmarks in ``slots``."""
        k = self.sensor.obs_dim
        sensor = self.sensor
        chosen = np.asarray(slots, dtype=np.intp)

        def landmarks(x: Array) -> Array:
            return x[ROBOT_DIM:, 0].reshape(-1, LANDMARK_DIM)[chosen]

        def jacobian(x: Array) -> Array:
            h_robot, h_landmark = sensor.jacobians(x[ROBOT, 0], landmarks(x))
            if not all_finite(h_robot, h_landmark):
                blocks = np.concatenate([h_robot, h_landmark], axis=-1).reshape(len(slots), -1)
                broken = [
                    self._landmark_ids[s] for s, row in zip(slots, blocks, strict=True) if not all_finite(row)
                ]
                raise FilterError(
                    f"update: the observation jacobian of landmarks {broken} is not finite (an estimate "
                    "at the robot's position?); the filter is unchanged"
                )
            return observation_matrix_of(h_robot, h_landmark, layout, x.shape[0])

        def predicted(x: Array) -> Array:
            return sensor.observe(x[ROBOT, 0], landmarks(x)).reshape(-1, 1)

        def residual(z_column: Array, z_predicted: Array) -> Array:
            return sensor.residual(z_column.reshape(-1, k), z_predicted.reshape(-1, k)).reshape(-1, 1)

        noise, layout = self._observation_layout(slots)
        try:
            if self.settings.update == "standard":
                kf = self._filter()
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

    def _observation_layout(self, slots: list[int]) -> tuple[Array, Layout]:
        """For observations of the landmarks in ``slots``: ``R`` of all (block diagonal),
        and the rows and columns of ``H`` that hold their landmark blocks; kept for the
        next step, which mostly observes the same landmarks."""
        key = tuple(slots)
        if self._observed is None or self._observed[0] != key:
            noise = block_diagonal(self.sensor.noise_cov, len(slots))
            self._observed = (key, noise, h_layout(slots, self.sensor.obs_dim))
        return self._observed[1], self._observed[2]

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
