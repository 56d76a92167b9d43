"""The SLAM belief: a Gaussian over the robot pose and the landmarks seen so far."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike

from .models import LANDMARK_DIM, ROBOT_DIM, Array
from .numerics import is_psd, is_symmetric, smallest_eigenvalue


class Ellipse(NamedTuple):
    """A confidence ellipse of a 2-D Gaussian, in matplotlib's ``Ellipse`` terms."""

    center: Array
    width: float
    height: float
    angle_deg: float


def confidence_ellipse(mean: ArrayLike, cov: ArrayLike, confidence: float = 0.95) -> Ellipse:
    """The ellipse holding ``confidence`` of the mass of ``N(mean, cov)`` in 2-D.

    Parameters
    ----------
    mean
        The centre, ``(2,)``.
    cov
        The 2×2 covariance, symmetric positive semi-definite.
    confidence
        The probability mass inside, in ``(0, 1)``; the axes scale with the χ² quantile of
        2 degrees of freedom.

    Returns
    -------
    Ellipse
        Centre, full width and height (major and minor axis) and the major axis's angle.

    Raises
    ------
    ValueError
        If ``confidence`` is not in ``(0, 1)``.
    """
    if not 0.0 < confidence < 1.0:
        raise ValueError(f"confidence must lie in (0, 1), got {confidence}")
    cov2 = np.asarray(cov, dtype=float)
    eigenvalues, eigenvectors = np.linalg.eigh(cov2)
    scale = -2.0 * math.log1p(-confidence)  # the χ² quantile with 2 degrees of freedom
    major, minor = np.sqrt(np.clip(eigenvalues[::-1], 0.0, None) * scale)
    angle = float(np.degrees(np.arctan2(eigenvectors[1, 1], eigenvectors[0, 1])))
    return Ellipse(np.asarray(mean, dtype=float).copy(), 2.0 * major, 2.0 * minor, angle)


def landmark_slice(slot: int) -> slice:
    """State indices of the landmark in state slot ``slot`` (0 is the first landmark)."""
    start = ROBOT_DIM + LANDMARK_DIM * slot
    return slice(start, start + LANDMARK_DIM)


@dataclass(frozen=True, eq=False)
class Belief:
    """Mean and covariance of ``[x_r, y_r, φ_r, x_f1, y_f1, …]`` with landmark ids by slot.

    Arrays are copied and made read-only, so a belief can be shared freely.

    Parameters
    ----------
    mean
        ``(M,)`` with ``M = 3 + 2·len(landmark_ids)``: the pose, then each landmark's
        ``[x, y]`` in slot order.
    cov
        ``(M, M)``, symmetric positive semi-definite (up to :mod:`activeslam.numerics`'s
        tolerances).
    landmark_ids
        The id of the landmark in each slot, unique integers.

    Raises
    ------
    ValueError
        If the shapes do not match, a value is not finite, an id is not an integer or
        repeats, or ``cov`` is not symmetric positive semi-definite.
    """

    mean: Array
    cov: Array
    landmark_ids: tuple[int, ...] = ()
    robot_mean: Array = field(init=False, repr=False)
    """Estimated pose ``[x, y, φ]`` (a copy, so that keeping it keeps nothing else)."""
    robot_cov: Array = field(init=False, repr=False)
    """``P_rr``, the 3×3 pose covariance (a copy, so that keeping it does not keep ``cov``)."""

    def __post_init__(self) -> None:
        mean = np.array(self.mean, dtype=float)
        cov = np.array(self.cov, dtype=float)
        ids = tuple(self.landmark_ids)
        n = ROBOT_DIM + LANDMARK_DIM * len(ids)
        if mean.shape != (n,):
            raise ValueError(f"belief mean must have shape ({n},) for {len(ids)} landmarks, got {mean.shape}")
        if cov.shape != (n, n):
            raise ValueError(f"belief cov must have shape ({n}, {n}), got {cov.shape}")
        if not (np.all(np.isfinite(mean)) and np.all(np.isfinite(cov))):
            raise ValueError("belief mean and cov must be finite")
        if not all(isinstance(i, int | np.integer) and not isinstance(i, bool) for i in ids):
            raise ValueError(f"belief landmark ids must be integers, got {ids}")
        ids = tuple(int(i) for i in ids)
        if len(set(ids)) != len(ids):
            raise ValueError(f"belief landmark ids must be unique, got {ids}")
        if not is_symmetric(cov):
            raise ValueError("belief cov must be symmetric")
        if not is_psd(cov):
            raise ValueError(
                "belief cov must be positive semi-definite; smallest eigenvalue "
                f"{smallest_eigenvalue(cov):.3g}"
            )
        self._freeze(mean, cov, ids)

    def _freeze(self, mean: Array, cov: Array, ids: tuple[int, ...]) -> None:
        """Hold ``mean``, ``cov`` (made read-only) and ``ids``, and the pose's own copies."""
        mean.flags.writeable = False
        cov.flags.writeable = False
        robot_mean, robot_cov = mean[:ROBOT_DIM].copy(), cov[:ROBOT_DIM, :ROBOT_DIM].copy()
        robot_mean.flags.writeable = False
        robot_cov.flags.writeable = False
        for name, value in (
            ("mean", mean),
            ("cov", cov),
            ("landmark_ids", ids),
            ("robot_mean", robot_mean),
            ("robot_cov", robot_cov),
        ):
            object.__setattr__(self, name, value)

    @classmethod
    def trusted(cls, mean: Array, cov: Array, landmark_ids: tuple[int, ...]) -> Belief:
        """A belief of a filter's own estimate, not checked again: ``mean`` and ``cov``
        float arrays of matching shapes that the caller no longer writes to (they are
        made read-only and shared, not copied), ``landmark_ids`` a tuple of distinct
        ``int``. What :class:`~activeslam.ekf.SlamEKF` makes every step, whose outputs
        are checked by the filter (:func:`~activeslam.ekf.invalidity`)."""
        belief = cls.__new__(cls)
        belief._freeze(mean, cov, landmark_ids)
        return belief

    @cached_property
    def trace(self) -> float:
        """``trace(P)`` (computed once: every step's series and metrics ask for it)."""
        return float(np.trace(self.cov))

    @property
    def num_states(self) -> int:
        """M, the length of the state vector."""
        return int(self.mean.shape[0])

    @property
    def num_landmarks(self) -> int:
        """Landmarks in the state."""
        return len(self.landmark_ids)

    @property
    def landmark_means(self) -> Array:
        """``(m, 2)`` landmark estimates in slot order."""
        return self.mean[ROBOT_DIM:].reshape(-1, LANDMARK_DIM)

    def slot(self, landmark_id: int) -> int:
        """State slot of a landmark id; ``KeyError`` naming the known ids if absent."""
        try:
            return self.landmark_ids.index(landmark_id)
        except ValueError:
            raise KeyError(
                f"landmark {landmark_id!r} is not in the belief; known: {list(self.landmark_ids)}"
            ) from None

    def landmark_mean(self, landmark_id: int) -> Array:
        """Estimated ``[x, y]`` of one landmark (``KeyError`` if it is not in the belief)."""
        return self.mean[landmark_slice(self.slot(landmark_id))]

    def landmark_cov(self, landmark_id: int) -> Array:
        """2×2 covariance block of one landmark (``KeyError`` if it is not in the belief)."""
        block = landmark_slice(self.slot(landmark_id))
        return self.cov[block, block]

    def robot_ellipse(self, confidence: float = 0.95) -> Ellipse:
        """Confidence ellipse of the robot position (see :func:`confidence_ellipse`)."""
        return confidence_ellipse(self.robot_mean[:2], self.robot_cov[:2, :2], confidence)

    def landmark_ellipse(self, landmark_id: int, confidence: float = 0.95) -> Ellipse:
        """Confidence ellipse of one landmark (see :func:`confidence_ellipse`); ``KeyError``
        if it is not in the belief."""
        return confidence_ellipse(self.landmark_mean(landmark_id), self.landmark_cov(landmark_id), confidence)

    def landmark_ellipses(self, confidence: float = 0.95) -> list[Ellipse]:
        """Confidence ellipses of every landmark, in slot order."""
        return [self.landmark_ellipse(i, confidence) for i in self.landmark_ids]

    def summary(self) -> dict[str, Any]:
        """The robot's and each landmark's mean and covariance block, JSON-ready (the
        cross-covariances are left out)."""
        return {
            "robot": {"mean": self.robot_mean.tolist(), "cov": self.robot_cov.tolist()},
            "landmarks": [
                {"id": i, "mean": self.landmark_mean(i).tolist(), "cov": self.landmark_cov(i).tolist()}
                for i in self.landmark_ids
            ],
        }

    @classmethod
    def for_robot(cls, pose: ArrayLike, pose_cov: ArrayLike) -> Belief:
        """A belief over the pose alone, before any landmark is seen.

        Parameters
        ----------
        pose
            ``[x, y, φ]``.
        pose_cov
            Its 3×3 covariance.
        """
        return cls(np.asarray(pose, dtype=float), np.asarray(pose_cov, dtype=float), ())
