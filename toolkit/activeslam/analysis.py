"""Information-matrix analysis of §III.A: why moving to a new observation point pays.

Observing from a fixed pose adds ``J = Hᵀ R⁻¹ H`` (eq. 10–11) at every step. ``H`` is
rank-deficient, so observing forever makes the information infinite only in the range of
``J``: the smallest eigenvalue stays bounded, by the information the prior holds in the
null space of ``J``. :class:`InformationLimit` carries that limit exactly, as a basis of
the directions whose information stays finite and the information in them, so the limits
come from null spaces and closed forms rather than from iterating.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np
import scipy.linalg

from .ekf import observation_matrix
from .models import ROBOT_DIM, Array, SensorModel

RANK_TOLERANCE = 1e-10
"""Singular values below this fraction of the largest count as zero in null spaces."""


def observation_information(
    sensor: SensorModel, pose: Array, landmarks: Array, observed: Sequence[int] | None = None
) -> Array:
    """``J = Hᵀ R⁻¹ H`` (eq. 10) of one observation from ``pose`` of the landmarks in slots
    ``observed`` (default all), for the state ``[pose, landmarks…]``.

    Parameters
    ----------
    sensor
        The sensor, for ``H`` (eq. 9) and ``R``.
    pose
        ``[x, y, φ]`` the observation is made from.
    landmarks
        ``(m, 2)`` landmark positions, the state's landmarks in slot order.
    observed
        The slots observed (default: all).

    Returns
    -------
    Array
        ``(3 + 2m, 3 + 2m)`` information added by the observation.
    """
    landmarks = np.asarray(landmarks, dtype=float).reshape(-1, 2)
    slots = list(range(landmarks.shape[0])) if observed is None else list(observed)
    n = ROBOT_DIM + 2 * landmarks.shape[0]
    pose = np.asarray(pose, dtype=float)
    h = observation_matrix(sensor, pose, landmarks[slots], slots, n)
    noise = np.kron(np.eye(len(slots)), sensor.noise_cov)
    return np.asarray(h.T @ np.linalg.solve(noise, h))


def pose_block_noise(num_states: int, variance: float | Sequence[float]) -> Array:
    """Process noise ``diag(q)`` on the pose block of a ``num_states`` covariance."""
    noise = np.zeros((num_states, num_states))
    noise[:ROBOT_DIM, :ROBOT_DIM] = np.diag(np.broadcast_to(np.asarray(variance, float), ROBOT_DIM))
    return noise


def _null_basis(matrix: Array) -> Array:
    return np.asarray(scipy.linalg.null_space(matrix, rcond=RANK_TOLERANCE))


@dataclass(frozen=True, eq=False)
class InformationLimit:
    """Information that is infinite outside the span of ``basis`` and ``information`` in it.

    ``basis`` (``n × d``, orthonormal columns) spans the directions whose information is
    finite; ``information`` (``d × d``) is the information in those coordinates. A plain
    information matrix is the case ``basis = I``.
    """

    basis: Array
    information: Array

    @classmethod
    def of(cls, information: Array) -> InformationLimit:
        """A finite information matrix."""
        information = np.asarray(information, dtype=float)
        return cls(np.eye(information.shape[0]), information)

    def observe_forever(self, gain: Array) -> InformationLimit:
        """The limit of adding ``gain`` (``J``) infinitely often: infinite in its range."""
        compressed_gain = self.basis.T @ gain @ self.basis
        keep = _null_basis(compressed_gain)
        return InformationLimit(self.basis @ keep, keep.T @ self.information @ keep)

    def add_noise(self, noise: Array) -> InformationLimit:
        """Add ``noise`` to the covariance: ``P = B I⁻¹ Bᵀ + Q``, then back to information."""
        covariance = self.covariance() + noise
        values, vectors = np.linalg.eigh(0.5 * (covariance + covariance.T))
        finite = values > RANK_TOLERANCE * max(float(values.max()), 1.0)
        return InformationLimit(vectors[:, finite], np.diag(1.0 / values[finite]))

    def covariance(self) -> Array:
        """``B I⁻¹ Bᵀ``: zero variance in the directions of infinite information."""
        return np.asarray(self.basis @ np.linalg.solve(self.information, self.basis.T))

    def min_eigenvalue(self) -> float:
        """The smallest eigenvalue of the (limit) information matrix; ∞ if all is infinite."""
        if self.information.size == 0:
            return float("inf")
        return float(np.linalg.eigvalsh(self.information)[0])


def stationary_limit(prior: Array, gain: Array) -> float:
    """Bound on λ_min of ``prior + k·gain`` as ``k → ∞`` (observing forever from one pose)."""
    return InformationLimit.of(prior).observe_forever(gain).min_eigenvalue()


def moved_limit(prior: Array, first_gain: Array, second_gain: Array, noise: Array) -> float:
    """λ_min after observing forever at one pose, adding ``noise`` to the covariance while
    moving, then observing forever at a second pose."""
    return (
        InformationLimit.of(prior)
        .observe_forever(first_gain)
        .add_noise(noise)
        .observe_forever(second_gain)
        .min_eigenvalue()
    )


def finite_moved_min_eigenvalue(
    prior: Array, first_gain: Array, second_gain: Array, noise: Array, observations: int
) -> float:
    """The same as :func:`moved_limit` with ``observations`` observations at each pose."""
    first = prior + observations * first_gain
    moved = np.linalg.inv(np.linalg.inv(first) + noise)
    return float(np.linalg.eigvalsh(moved + observations * second_gain)[0])


PAPER_EXAMPLE: dict[str, Any] = {
    "prior": [100.0, 100.0, 100.0, 1.0, 1.0],
    "beacon": [0.0, 0.0],
    "observation_cov": [0.2, 0.1],
    "first_pose": [5.0, 5.0, 0.0],
    "second_pose": [7.0, 0.0, 0.0],
    "process_noise": [0.0, 0.2, 0.5],
}
"""The inputs of the paper's worked example (§III.A). The heading is not given; the
range-bearing Jacobian does not depend on it."""

PAPER_REPORTED: dict[str, Any] = {"stationary": 2.9038, "moved": {"0": 50.5, "0.2": 3.4986, "0.5": 1.9605}}
"""What the paper reports for :data:`PAPER_EXAMPLE`, for comparison only."""


def worked_example(sensor: SensorModel, example: dict[str, Any] = PAPER_EXAMPLE) -> dict[str, Any]:
    """λ_min limits of the §III.A example, computed with ``sensor`` (whose ``R`` must be
    the example's observation covariance).

    Parameters
    ----------
    sensor
        A range-bearing sensor with the example's ``R`` (the ``info-example`` scenario's).
    example
        The example's inputs: prior (eq. 12), beacon, the two poses and the process noises
        (default :data:`PAPER_EXAMPLE`).

    Returns
    -------
    dict
        ``stationary``: the bound observing forever from the first pose; ``moved``: process
        noise (as text, ``"0.2"``) → the bound after moving to the second pose. Compare
        :data:`PAPER_REPORTED`.
    """
    prior = np.diag(example["prior"])
    beacon = np.asarray([example["beacon"]], dtype=float)
    first = observation_information(sensor, np.asarray(example["first_pose"]), beacon)
    second = observation_information(sensor, np.asarray(example["second_pose"]), beacon)
    moved = {
        f"{q:g}": moved_limit(prior, first, second, pose_block_noise(prior.shape[0], q))
        for q in example["process_noise"]
    }
    return {"stationary": stationary_limit(prior, first), "moved": moved}
