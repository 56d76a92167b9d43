"""Covariance-only look-ahead under Assumptions II and III (eq. 13 and 16).

At every predicted step the pose moves by the motion model with zero noise, the
landmarks in the state that the sensor's ``visible`` says are seen from the *predicted*
pose are used, and the covariance is updated with zero innovation, so the mean moves by
prediction only (eq. 15). Landmarks not yet in the state are not predicted.

The engine evaluates the whole tree of control sequences over ``U`` level by level:
each node is computed once from its parent (prefix sharing), all the nodes of a level in
one ``(B, n, n)`` batch, and levels too large for the memory budget in chunks. The models'
own vectorised methods do the math, as in :class:`~activeslam.ekf.SlamEKF`.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .belief import Belief
from .errors import ConfigurationError
from .models import LANDMARK_DIM, ROBOT_DIM, Array, MotionModel, SensorModel
from .options import integer, real_number
from .planning import Objective, PlanningProblem

TIE_TOLERANCE = 1e-12
"""Objectives within this relative distance of the best count as tied; the first
sequence in lexicographic order of control indices wins a tie."""

DEFAULT_MEMORY_MB = 512.0
"""Default bound on the working memory of one search."""

_WORKING_COPIES = 4
"""Arrays of a node's size alive at once while a level is expanded (covariance, the
repeated parent, gain and temporaries), used to size chunks."""


def predict_nodes(motion: MotionModel, poses: Array, covs: Array, controls: Array) -> tuple[Array, Array]:
    """Eq. (5) on a batch: only the robot rows and columns of each ``P`` change.

    ``covs`` is overwritten; pass a copy if the input must be kept.
    """
    f1, f2 = motion.jacobians(poses, controls)
    robot = slice(0, ROBOT_DIM)
    rest = slice(ROBOT_DIM, None)
    noise = f2 @ motion.noise_cov @ np.swapaxes(f2, -1, -2)
    covs[:, robot, robot] = f1 @ covs[:, robot, robot] @ np.swapaxes(f1, -1, -2) + noise
    cross = f1 @ covs[:, robot, rest]
    covs[:, robot, rest] = cross
    covs[:, rest, robot] = np.swapaxes(cross, -1, -2)
    return motion.step(poses, controls), covs


def update_nodes(sensor: SensorModel, poses: Array, covs: Array, landmarks: Array) -> Array:
    """Eq. (7)–(8) with zero innovation for the landmarks visible from each pose.

    A landmark that is not visible gets zero rows in ``H``, which leaves ``P`` exactly as
    an update without it would. Uses the block structure of ``H`` (each landmark's rows
    touch the robot and that landmark only) to form ``P Hᵀ`` and ``S``.
    """
    m = landmarks.shape[0]
    if m == 0:
        return covs
    batch, n = covs.shape[0], covs.shape[1]
    k = sensor.obs_dim
    seen = sensor.visible(poses, landmarks)[..., None, None]
    h_robot, h_landmark = sensor.jacobians(poses, landmarks)
    h_robot = np.where(seen, h_robot, 0.0)
    h_landmark = np.where(seen, h_landmark, 0.0)
    landmark_columns = covs[:, :, ROBOT_DIM:].reshape(batch, n, m, LANDMARK_DIM)
    pht = np.einsum("bni,bmki->bnmk", covs[:, :, :ROBOT_DIM], h_robot) + np.einsum(
        "bnmi,bmki->bnmk", landmark_columns, h_landmark
    )
    pht = pht.reshape(batch, n, m * k)
    hpht = np.einsum("bmki,bij->bmkj", h_robot, pht[:, :ROBOT_DIM]) + np.einsum(
        "bmki,bmij->bmkj", h_landmark, pht[:, ROBOT_DIM:].reshape(batch, m, LANDMARK_DIM, m * k)
    )
    innovation_cov = hpht.reshape(batch, m * k, m * k) + np.kron(np.eye(m), sensor.noise_cov)
    gain_t = np.linalg.solve(innovation_cov, np.swapaxes(pht, -1, -2))
    updated = covs - pht @ gain_t
    return 0.5 * (updated + np.swapaxes(updated, -1, -2))


@dataclass(frozen=True)
class SearchResult:
    """The best control sequence of an exhaustive search."""

    indices: tuple[int, ...]
    """Rows of ``U``, one per step."""
    objective: float
    """Objective of the predicted covariance after the last step."""
    nodes: int
    """Predicted steps evaluated (tree nodes below the root)."""


class _Best:
    """The running optimum over chunks visited in lexicographic order."""

    def __init__(self) -> None:
        self.value = np.inf
        self.leaf = -1

    def offer(self, values: Array, leaves: Array) -> None:
        finite = np.where(np.isnan(values), np.inf, values)
        low = float(finite.min())
        if low < self.value - TIE_TOLERANCE * abs(self.value) or self.leaf < 0:
            threshold = low + TIE_TOLERANCE * abs(low)
            first = int(np.flatnonzero(finite <= threshold)[0])
            self.value, self.leaf = float(finite[first]), int(leaves[first])


class LookaheadEngine:
    """Exhaustive search of ``U^N`` by covariance-only prediction (eq. 16)."""

    def __init__(
        self,
        problem: PlanningProblem,
        objective: Objective,
        *,
        max_memory_mb: float = DEFAULT_MEMORY_MB,
    ) -> None:
        self.problem = problem
        self.objective = objective
        self.max_bytes = real_number("max_memory_mb", max_memory_mb, strictly_positive=True) * 2**20

    def rollout(self, belief: Belief, indices: Sequence[int]) -> list[tuple[Array, Array]]:
        """``(pose, P)`` after each step of one control sequence, one node at a time."""
        controls = self._controls(indices)
        poses, covs = belief.robot_mean[None, :].copy(), belief.cov[None].copy()
        landmarks = belief.landmark_means
        path = []
        for u in controls:
            poses, covs = predict_nodes(self.problem.motion, poses, covs, u[None])
            covs = update_nodes(self.problem.sensor, poses, covs, landmarks)
            path.append((poses[0].copy(), covs[0].copy()))
        return path

    def evaluate(self, belief: Belief, indices: Sequence[int]) -> float:
        """Objective after the last step of one control sequence."""
        _, cov = self.rollout(belief, indices)[-1]
        return float(self.objective(cov[None])[0])

    def search(self, belief: Belief, horizon: int) -> SearchResult:
        """The sequence in ``U^horizon`` of least objective; ties to the lexicographic first."""
        horizon = integer("horizon", horizon, minimum=1)
        count = self.problem.controls.shape[0]
        n = belief.num_states
        node_bytes = 8 * (n * n + n * 2 * belief.num_landmarks + ROBOT_DIM) * _WORKING_COPIES
        chunk = max(int(self.max_bytes // (node_bytes * horizon * count)), 1)
        landmarks = belief.landmark_means
        best = _Best()
        evaluated = 0

        def visit(poses: Array, covs: Array, prefixes: Array, depth: int) -> None:
            nonlocal evaluated
            parents = poses.shape[0]
            child_poses = np.repeat(poses, count, axis=0)
            child_covs = np.repeat(covs, count, axis=0)
            controls = np.tile(self.problem.controls, (parents, 1))
            child_poses, child_covs = predict_nodes(self.problem.motion, child_poses, child_covs, controls)
            child_covs = update_nodes(self.problem.sensor, child_poses, child_covs, landmarks)
            leaves = (prefixes[:, None] * count + np.arange(count)).ravel()
            evaluated += child_poses.shape[0]
            if depth + 1 == horizon:
                best.offer(np.asarray(self.objective(child_covs), dtype=float), leaves)
                return
            for start in range(0, child_poses.shape[0], chunk):
                part = slice(start, start + chunk)
                visit(child_poses[part], child_covs[part], leaves[part], depth + 1)

        visit(belief.robot_mean[None, :].copy(), belief.cov[None].copy(), np.zeros(1, dtype=np.int64), 0)
        return SearchResult(self._digits(best.leaf, count, horizon), best.value, evaluated)

    def _controls(self, indices: Sequence[int]) -> Array:
        count = self.problem.controls.shape[0]
        if len(indices) == 0 or not all(isinstance(i, int | np.integer) and 0 <= i < count for i in indices):
            raise ConfigurationError(
                f"a control sequence must be one or more row indices of U (0 to {count - 1}), "
                f"got {list(indices)!r}"
            )
        return self.problem.controls[list(indices)]

    @staticmethod
    def _digits(leaf: int, base: int, length: int) -> tuple[int, ...]:
        digits = []
        for _ in range(length):
            leaf, digit = divmod(leaf, base)
            digits.append(digit)
        return tuple(reversed(digits))
