"""Covariance-only look-ahead under Assumptions II and III (eq. 13 and 16).

At every predicted step the pose moves by the motion model with zero noise, the
landmarks in the state that the sensor's ``visible`` says are seen from the *predicted*
pose are used, and the covariance is updated with zero innovation, so the mean moves by
prediction only (eq. 15). Landmarks not yet in the state are not predicted.

The engine evaluates the whole tree of control sequences over ``U``: each node once,
from its parent (prefix sharing), and no more nodes at a time than the memory budget
allows. For the trace family every subtree that fits the budget (the whole tree, for the
searches planners make in closed loop) is one batch: the models are called once per kind
for all its levels (:meth:`LookaheadEngine.subtree`) and the backend evaluates it in one
call, depth first; larger trees are expanded level by level down to subtrees that fit. The
models' own vectorised methods give poses, Jacobians and visibility, as in
:class:`~activeslam.ekf.SlamEKF`; the covariance algebra uses the structure of the
problem:

- prediction changes only the robot rows and columns of ``P``;
- only the visible landmarks enter the update, and each one's rows of ``H`` touch the
  robot and that landmark alone, so ``P Hᵀ`` and ``S`` come from ``3 + 2`` columns per
  landmark instead of a dense ``H``;
- ``S = L Lᵀ`` (Cholesky) and the update is ``P − VᵀV`` with ``V = L⁻¹ H P``;
- at the leaves of the tree only the objective is needed: for the trace family
  (``f(P) = w · diag P``) it is ``w · diag P⁻ − Σ w V²`` and the updated matrix is never
  formed.

Two backends do that algebra: ``numpy`` (the reference) and ``numba`` (compiled loops
over nodes, ``activeslam._kernels``; built ahead of time at install, so that a fresh
process pays no compiler start-up, else compiled by numba on first use).
"""

from __future__ import annotations

import importlib
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from functools import cache
from types import ModuleType
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from ._compiled import ahead_of_time_kernels, just_in_time_kernels
from .belief import Belief
from .errors import ConfigurationError, SearchTooLargeError
from .models import LANDMARK_DIM, ROBOT_DIM, Array, MotionModel
from .options import Option, integer, one_of
from .planning import DiagonalObjective, Objective, PlanningProblem

TIE_TOLERANCE = 1e-12
"""Objectives within this relative distance of the best count as tied; the first
sequence in lexicographic order of control indices wins a tie."""

DEFAULT_MEMORY_MB = 512.0
"""Default bound on the working memory of one search."""

VISIBILITY_ARRAYS = 8
"""Arrays of one number per (pose, point) pair a sensor's ``visible`` may build at once
(offsets, distances, angles, masks): what :meth:`LookaheadEngine.visible` budgets for."""

DEFAULT_MAX_NODES = 50_000_000
"""Default bound on the tree nodes of one exhaustive search (about a minute's work at
m = 7, ``|U| = 7`` on one core); a larger search is refused before it starts."""

MAX_MEMORY_MB = Option(
    "number",
    DEFAULT_MEMORY_MB,
    "Bound on the working memory of one search, in MiB.",
    positive=True,
    name="max_memory_mb",
)
"""The engine's ``max_memory_mb``, declared once: the engine checks it, and a planner that
passes it on declares this as its option."""
MAX_NODES = Option(
    "integer",
    DEFAULT_MAX_NODES,
    "Largest search tree (predicted filter steps) allowed; a larger one is refused at once.",
    minimum=1,
    name="max_nodes",
)
"""The engine's ``max_nodes``, declared once, as :data:`MAX_MEMORY_MB` is."""

LEVEL_CACHE_ROWS = 4096
"""Levels of the tree (:meth:`LookaheadEngine.level`) of at most this many nodes are kept
by the engine from one search to the next: a small search spends more on building its
index arrays than on keeping them."""

BACKENDS = ("numpy", "numba")

Indices = NDArray[np.integer[Any]]
Mask = NDArray[np.bool_]


@dataclass(frozen=True, eq=False)
class Children:
    """The model quantities of a batch of children, shared by both backends."""

    parent_of: Indices
    """``(B,)`` index of each child's parent in the parent batch."""
    poses: Array
    """``(B, 3)`` predicted poses."""
    f1: Array
    """``(B, 3, 3)`` ``∂f/∂pose``."""
    f2: Array
    """``(B, 3, q)`` ``∂f/∂d``."""
    seen: Mask
    """``(B, m)`` landmarks in the state visible from the predicted pose."""
    h_robot: Array
    """``(B, m, k, 3)`` observation Jacobians of every landmark in the state."""
    h_landmark: Array
    """``(B, m, k, 2)``."""

    def rows(self, start: int, stop: int) -> Children:
        """Children ``start … stop − 1``, their parents counted from the first one's (one
        level of a batch that holds several, level after level)."""
        parent_of = self.parent_of[start:stop]
        return Children(
            parent_of - parent_of[0],
            self.poses[start:stop],
            self.f1[start:stop],
            self.f2[start:stop],
            self.seen[start:stop],
            self.h_robot[start:stop],
            self.h_landmark[start:stop],
        )


def next_poses(motion: MotionModel, poses: Array, parent_of: Indices, controls: Array) -> Array:
    """The one stepping primitive: ``(B, 3)`` the noise-free motion of each ``poses[parent_of[i]]``
    by ``controls[i]`` (Assumption III), batched as the models step.

    Every prediction of a pose goes through it: the engine's search, rollouts and
    visibility walks (:meth:`LookaheadEngine.step`), and a route's one-step steering."""
    return motion.step(poses[parent_of], controls)


def one_level(parents: int, controls: Array) -> tuple[Indices, Array]:
    """``(parent_of, controls)`` of one level of the tree over ``controls`` (``U``) below
    ``parents`` nodes: every control after every parent, parent by parent (lexicographic)."""
    return np.repeat(np.arange(parents), controls.shape[0]), np.tile(controls, (parents, 1))


class NumpyAlgebra:
    """The reference covariance algebra, vectorised over the batch with numpy."""

    name = "numpy"
    inner_covariances = 4
    """``n × n`` arrays per inner node of a subtree (:meth:`subtree_leaf_values`) alive at once."""

    def __init__(self, motion_noise: Array, sensor_noise: Array) -> None:
        self.motion_noise = motion_noise
        self.sensor_noise = sensor_noise

    @staticmethod
    def _visible(c: Children) -> tuple[Indices, Array, Array]:
        """Slots ``(B, v)`` of the visible landmarks (padded) and their Jacobians, zero on pads."""
        visible = int(c.seen.sum(axis=1).max()) if c.seen.size else 0
        slots = np.argsort(~c.seen, axis=1, kind="stable")[:, :visible]
        mask = np.take_along_axis(c.seen, slots, axis=1)[:, :, None, None]
        index = slots[:, :, None, None]
        h_robot = np.where(mask, np.take_along_axis(c.h_robot, index, axis=1), 0.0)
        h_landmark = np.where(mask, np.take_along_axis(c.h_landmark, index, axis=1), 0.0)
        return slots, h_robot, h_landmark

    def _predicted_rows(self, covs: Array, c: Children, slots: Indices) -> tuple[Array, Array]:
        """Robot rows ``(B, 3, n)`` and visible landmark rows ``(B, v, 2, n)`` of ``P⁻``."""
        f1t = np.swapaxes(c.f1, -1, -2)
        robot = c.f1 @ covs[c.parent_of, :ROBOT_DIM, :]
        noise = c.f2 @ self.motion_noise @ np.swapaxes(c.f2, -1, -2)
        robot[:, :, :ROBOT_DIM] = robot[:, :, :ROBOT_DIM] @ f1t + noise
        rows = ROBOT_DIM + LANDMARK_DIM * slots[:, :, None] + np.arange(LANDMARK_DIM)
        landmark = covs[c.parent_of[:, None, None], rows, :]
        landmark[..., :ROBOT_DIM] = landmark[..., :ROBOT_DIM] @ f1t[:, None]
        return robot, landmark

    def _whitened(self, covs: Array, c: Children) -> tuple[Array, Array]:
        """``V = L⁻¹ H P⁻`` with ``L Lᵀ = S``, and the robot rows of ``P⁻``."""
        slots, h_robot, h_landmark = self._visible(c)
        robot, landmark = self._predicted_rows(covs, c, slots)
        batch, visible, k = h_robot.shape[:3]
        n = covs.shape[-1]
        if visible == 0:
            return np.zeros((batch, 0, n)), robot
        per_landmark = (h_robot.reshape(batch, visible * k, ROBOT_DIM) @ robot).reshape(batch, visible, k, n)
        per_landmark += h_landmark @ landmark
        hp = per_landmark.reshape(batch, visible * k, n)
        columns = ROBOT_DIM + LANDMARK_DIM * slots[:, None, :, None] + np.arange(LANDMARK_DIM)
        at_landmarks = np.take_along_axis(hp[:, :, None, :], columns, axis=3)  # (B, vk, v, 2)
        s = hp[:, :, :ROBOT_DIM] @ np.swapaxes(h_robot.reshape(batch, visible * k, ROBOT_DIM), -1, -2)
        s += np.swapaxes(np.swapaxes(at_landmarks, 1, 2) @ np.swapaxes(h_landmark, -1, -2), 1, 2).reshape(
            batch, visible * k, visible * k
        )
        s += np.kron(np.eye(visible), self.sensor_noise)
        return forward_substitute(np.asarray(np.linalg.cholesky(s), dtype=float), hp), robot

    def leaf_values(self, covs: Array, c: Children, weights: Array) -> Array:
        """``w · diag(P⁺)`` of every child, without forming ``P⁺``."""
        whitened, robot = self._whitened(covs, c)
        diagonal = np.diagonal(covs, axis1=1, axis2=2)[c.parent_of].copy()
        diagonal[:, :ROBOT_DIM] = np.diagonal(robot[:, :, :ROBOT_DIM], axis1=1, axis2=2)
        return np.asarray(diagonal @ weights - (whitened**2).sum(axis=1) @ weights)

    def child_covariances(self, covs: Array, c: Children) -> Array:
        """``P⁺`` of every child, ``(B, n, n)``."""
        whitened, robot = self._whitened(covs, c)
        children = covs[c.parent_of]
        children[:, :ROBOT_DIM, :] = robot
        children[:, ROBOT_DIM:, :ROBOT_DIM] = np.swapaxes(robot[:, :, ROBOT_DIM:], -1, -2)
        if whitened.shape[1]:
            children -= np.swapaxes(whitened, -1, -2) @ whitened
        return 0.5 * (children + np.swapaxes(children, -1, -2))

    def subtree_leaf_values(self, covs: Array, c: Children, weights: Array, count: int, depth: int) -> Array:
        """``w · diag(P⁺)`` of the leaves ``depth`` levels below ``covs``, level by level
        through every inner node's full covariance."""
        start, width = 0, covs.shape[0]
        for _ in range(depth - 1):
            width *= count
            covs = self.child_covariances(covs, c.rows(start, start + width))
            start += width
        return self.leaf_values(covs, c.rows(start, start + width * count), weights)


def forward_substitute(lower: Array, rhs: Array) -> Array:
    """``X`` with ``lower @ X = rhs`` for a batch of lower-triangular ``lower``.

    Loops over the small dimension and vectorises over the batch (numpy has no batched
    triangular solve).
    """
    out = np.empty_like(rhs)
    for p in range(rhs.shape[1]):
        row = rhs[:, p : p + 1, :]
        if p:
            row = row - lower[:, p : p + 1, :p] @ out[:, :p, :]
        out[:, p : p + 1, :] = row / lower[:, p, p, None, None]
    return out


class Algebra(Protocol):
    """What a backend computes for a batch of children."""

    name: str
    inner_covariances: int
    """``n × n`` arrays per inner node of a subtree (:meth:`subtree_leaf_values`) alive at once."""

    def leaf_values(self, covs: Array, c: Children, weights: Array) -> Array:
        """``w · diag(P⁺)`` of every child."""
        ...

    def child_covariances(self, covs: Array, c: Children) -> Array:
        """``P⁺`` of every child."""
        ...

    def subtree_leaf_values(self, covs: Array, c: Children, weights: Array, count: int, depth: int) -> Array:
        """``w · diag(P⁺)`` of the leaves of the trees of ``depth`` levels below each of
        ``covs``: ``c`` holds every level's children, level after level, node ``i`` of a
        level the parent of nodes ``count·i … count·i + count − 1`` of the next; the leaves
        in that order."""
        ...


_AHEAD_OF_TIME_KERNELS = ahead_of_time_kernels()
"""Loaded with this module: an extension module loads in well under a millisecond, while
numba, needed only without it, takes a third of a second to start."""


@cache
def compiled_kernels() -> ModuleType:
    """The kernels of the ``numba`` backend: the build made ahead of time from the current
    source if it is installed, else ``activeslam._kernels`` compiled by numba (with a
    warning that says why)."""
    return _AHEAD_OF_TIME_KERNELS or just_in_time_kernels()


def _c_array(array: NDArray[Any], dtype: type = float) -> NDArray[Any]:
    """``array`` as the kernels take it (C-contiguous, of ``dtype``); a copy only if needed."""
    return np.ascontiguousarray(array, dtype=dtype)


def _kernel_children(c: Children) -> tuple[NDArray[Any], ...]:
    """A batch of children as the kernels' typed tuple (``activeslam._kernels.SIGNATURES``)."""
    return (
        _c_array(c.parent_of, np.int64),
        _c_array(c.f1),
        _c_array(c.f2),
        _c_array(c.seen, np.bool_),
        _c_array(c.h_robot),
        _c_array(c.h_landmark),
    )


class NumbaAlgebra:
    """The covariance algebra as compiled loops over nodes (``kernels``: by default
    :func:`compiled_kernels`)."""

    name = "numba"
    inner_covariances = 0
    """None per node: the kernels keep one covariance per level of a subtree."""

    def __init__(self, motion_noise: Array, sensor_noise: Array, kernels: ModuleType | None = None) -> None:
        self.noises = (_c_array(motion_noise), _c_array(sensor_noise))
        self.kernels = compiled_kernels() if kernels is None else kernels

    def __getstate__(self) -> dict[str, Any]:
        """The kernels by module name (a module is neither copied nor pickled), so that a
        planner that holds an engine copies and pickles."""
        return {"noises": self.noises, "kernels": self.kernels.__name__}

    def __setstate__(self, state: dict[str, Any]) -> None:
        self.noises, self.kernels = state["noises"], importlib.import_module(state["kernels"])

    def leaf_values(self, covs: Array, c: Children, weights: Array) -> Array:
        """``w · diag(P⁺)`` of every child, without forming ``P⁺``."""
        out = np.empty(c.parent_of.shape[0])
        self.kernels.leaf_values(_c_array(covs), _kernel_children(c), self.noises, _c_array(weights), out)
        return out

    def subtree_leaf_values(self, covs: Array, c: Children, weights: Array, count: int, depth: int) -> Array:
        """``w · diag(P⁺)`` of the leaves ``depth`` levels below ``covs``, in one call of the
        kernels: depth first, one covariance per level alive."""
        out = np.empty(covs.shape[0] * count**depth)
        self.kernels.subtree_leaf_values(
            _c_array(covs), _kernel_children(c), self.noises, _c_array(weights), count, depth, out
        )
        return out

    def child_covariances(self, covs: Array, c: Children) -> Array:
        """``P⁺`` of every child, ``(B, n, n)``."""
        out = np.empty((c.parent_of.shape[0], covs.shape[1], covs.shape[2]))
        self.kernels.child_covariances(_c_array(covs), _kernel_children(c), self.noises, out)
        return out


def algebra(problem: PlanningProblem, backend: str) -> Algebra:
    """The covariance algebra of ``backend`` (``numpy`` or ``numba``)."""
    if one_of("backend", backend, BACKENDS) == "numpy":
        return NumpyAlgebra(problem.motion.noise_cov, problem.sensor.noise_cov)
    return NumbaAlgebra(problem.motion.noise_cov, problem.sensor.noise_cov)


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
        low = float(np.fmin.reduce(values)) if values.size else np.inf  # NaN-ignoring minimum
        if self.leaf < 0 or low < self.value - TIE_TOLERANCE * abs(self.value):
            first = int(np.argmax(values <= low + TIE_TOLERANCE * abs(low)))
            self.value, self.leaf = float(values[first]), int(leaves[first])


@dataclass(frozen=True)
class Rollouts:
    """A batch of sequences rolled out from one belief (:meth:`LookaheadEngine.roll`)."""

    poses: Array
    """``(B, L, 3)`` the predicted pose after each step."""
    seen: Mask
    """``(B, L, m)`` the landmarks in the state observed at each step."""
    objectives: Array
    """``(B,)`` the objective after the last step (as the search computes it; from the
    last covariances where they are kept)."""
    step_objectives: Array | None = None
    """``(B, L)`` the objective after every step, where asked for (``per_step``)."""
    covariances: Array | None = None
    """``(B, L, n, n)`` the predicted covariance after every step, where asked for."""


class LookaheadEngine:
    """Exhaustive search of ``U^N`` by covariance-only prediction (eq. 16).

    Every prediction steps through :meth:`step` (poses) and :meth:`children` (poses with
    the models' Jacobians and visibility): the search, the batched rollout :meth:`roll`
    (and :meth:`rollout`, :meth:`evaluate`, :meth:`evaluate_controls` on it) and the
    pose-only walks :meth:`walk` and :meth:`tree`. A subclass that overrides them plans
    another way everywhere a planner given it looks ahead.

    ``max_memory_mb`` bounds the arrays of one search (default 512); ``max_nodes`` the
    tree nodes one search may evaluate (:data:`DEFAULT_MAX_NODES`; a larger search raises
    :class:`~activeslam.errors.SearchTooLargeError` at once); ``backend`` is ``numba``
    (default) or ``numpy`` (the reference).
    """

    def __init__(
        self,
        problem: PlanningProblem,
        objective: Objective,
        *,
        max_memory_mb: float = DEFAULT_MEMORY_MB,
        max_nodes: int = DEFAULT_MAX_NODES,
        backend: str = "numba",
    ) -> None:
        self.problem = problem
        self.objective = objective
        self.max_bytes = MAX_MEMORY_MB.check(max_memory_mb) * 2**20
        self.max_nodes: int = MAX_NODES.check(max_nodes)
        self.backend = backend
        self.algebra = algebra(problem, backend)
        self._diagonal = objective if isinstance(objective, DiagonalObjective) else None
        self._weights_of: dict[int, Array | None] = {}
        self._levels: dict[int, tuple[Indices, Array]] = {}

    def _weights(self, num_states: int) -> Array | None:
        """The objective's diagonal weights for ``num_states`` states (kept per size), or
        ``None`` where it has none."""
        if num_states not in self._weights_of:
            weights = None if self._diagonal is None else self._diagonal.diagonal_weights(num_states)
            self._weights_of[num_states] = None if weights is None else np.asarray(weights, dtype=float)
        return self._weights_of[num_states]

    def node_count(self, horizon: int) -> int:
        """Tree nodes below the root of a search of ``U^horizon``: ``Σ_{d=1..N} |U|^d``."""
        count = self.problem.controls.shape[0]
        return count * horizon if count == 1 else (count ** (horizon + 1) - count) // (count - 1)

    def step(self, poses: Array, parent_of: Indices, controls: Array) -> Array:
        """``(B, 3)`` the predicted pose of each child ``(parent_of[i], controls[i])`` of
        ``poses``: :func:`next_poses` with the problem's motion model."""
        return next_poses(self.problem.motion, poses, parent_of, controls)

    def level(self, parents: int) -> tuple[Indices, Array]:
        """``(parent_of, controls)`` of every row of ``U`` after each of ``parents`` nodes
        (:func:`one_level`), read-only; kept up to :data:`LEVEL_CACHE_ROWS` nodes."""
        kept = self._levels.get(parents)
        if kept is not None:
            return kept
        level = one_level(parents, self.problem.controls)
        for array in level:
            array.flags.writeable = False
        if level[0].shape[0] <= LEVEL_CACHE_ROWS:
            self._levels[parents] = level
        return level

    def subtree(self, poses: Array, landmarks: Array, depth: int) -> Children:
        """The children of every level of the trees of ``depth`` levels below ``poses``, level
        after level (as :meth:`Algebra.subtree_leaf_values` reads them): the inner nodes'
        poses by :meth:`step`, a level at a time, then every node by one :meth:`children`."""
        inner = [poses]
        for _ in range(depth - 1):
            inner.append(self.step(inner[-1], *self.level(inner[-1].shape[0])))
        parents = np.concatenate(inner) if depth > 1 else poses
        return self.children(parents, landmarks, *self.level(parents.shape[0]))

    def _subtree_values(
        self, poses: Array, covs: Array, landmarks: Array, weights: Array, depth: int
    ) -> Array:
        """The leaf objectives of the subtrees of ``depth`` levels below ``poses`` (with
        covariances ``covs``); their model quantities are let go on return, before the next
        chunk's are built."""
        kids = self.subtree(poses, landmarks, depth)
        return self.algebra.subtree_leaf_values(covs, kids, weights, self.problem.controls.shape[0], depth)

    def _subtree_bytes(self, num_states: int, num_landmarks: int, depth: int) -> int:
        """Working memory of :meth:`subtree` and its leaf objectives below one node: the
        model quantities of every node (with what the sensor builds per landmark) and the
        backend's covariances of the inner nodes."""
        count = self.problem.controls.shape[0]
        k, q = self.problem.sensor.obs_dim, self.problem.motion.noise_cov.shape[0]
        inner = sum(count**d for d in range(depth))
        per_landmark = 8 * (5 * k + VISIBILITY_ARRAYS) + 1
        per_node = 8 * (4 * ROBOT_DIM + 9 + 3 * q) + per_landmark * num_landmarks
        per_inner = 8 * self.algebra.inner_covariances * num_states**2
        return (inner * count) * per_node + inner * per_inner

    def children(
        self,
        poses: Array,
        landmarks: Array,
        parent_of: Indices,
        controls: Array,
        seen: Mask | None = None,
    ) -> Children:
        """The children ``(parent_of[i], controls[i])`` with the problem's models: poses by
        :meth:`step`, the Jacobians at their parents' poses, and the landmarks each one
        observes, the sensor's ``visible`` from its predicted pose or ``seen`` (``(B, m)``)
        when given."""
        motion, sensor = self.problem.motion, self.problem.sensor
        f1, f2 = motion.jacobians(poses[parent_of], controls)
        predicted = self.step(poses, parent_of, controls)
        if landmarks.shape[0] == 0:
            batch, k = parent_of.shape[0], sensor.obs_dim
            return Children(
                parent_of,
                predicted,
                f1,
                f2,
                np.zeros((batch, 0), dtype=bool),
                np.zeros((batch, 0, k, ROBOT_DIM)),
                np.zeros((batch, 0, k, LANDMARK_DIM)),
            )
        if seen is None:
            seen = sensor.visible(predicted, landmarks)
        # A landmark the sensor does not see may sit where its Jacobian is undefined (exactly at
        # the predicted pose, say); both backends read the Jacobians of the seen ones only.
        with np.errstate(divide="ignore", invalid="ignore"):
            h_robot, h_landmark = sensor.jacobians(predicted, landmarks)
        return Children(parent_of, predicted, f1, f2, seen, h_robot, h_landmark)

    def _expand(
        self,
        poses: Array,
        covs: Array,
        landmarks: Array,
        parent_of: Indices,
        controls: Array,
        *,
        leaf: bool,
        weights: Array | None = None,
        seen: Mask | None = None,
    ) -> tuple[Children, Array]:
        """The children and either their objectives (``leaf``; from the diagonal
        ``weights`` when the objective has them) or their covariances."""
        c = self.children(poses, landmarks, parent_of, controls, seen)
        if leaf and weights is not None:
            return c, self.algebra.leaf_values(covs, c, weights)
        children = self.algebra.child_covariances(covs, c)
        if leaf:
            return c, self._values(children, None)
        return c, children

    def _values(self, covs: Array, weights: Array | None) -> Array:
        """The objective of each of ``covs`` (``(B, n, n)``), from ``weights`` where given."""
        if weights is not None:
            return np.asarray(np.diagonal(covs, axis1=1, axis2=2) @ weights, dtype=float)
        return np.asarray(self.objective(covs), dtype=float)

    def roll(
        self,
        belief: Belief,
        sequences: Array,
        *,
        seen: Mask | None = None,
        per_step: bool = False,
        covariances: bool = False,
    ) -> Rollouts:
        """A batch of sequences of any controls ``(B, L, control_dim)``, all from ``belief``,
        rolled out in one pass of ``L`` batched steps (eq. 13 and 16: noise-free motion,
        each visible landmark observed at its estimate).

        Parameters
        ----------
        belief
            The belief every sequence starts from.
        sequences
            ``(B, L >= 1, control_dim)``, rows of ``U`` or any other controls.
        seen
            ``(B, L, m)``, when given, fixes the landmarks observed at each step instead of
            the sensor's ``visible`` from the predicted pose (a finite-difference gradient
            on one smooth piece of the objective, :mod:`activeslam.refine`).
        per_step
            Also give the objective after every step (:attr:`Rollouts.step_objectives`).
        covariances
            Also keep the covariance after every step (:attr:`Rollouts.covariances`); the
            last objectives are then of the last covariances.

        Raises
        ------
        ConfigurationError
            If ``sequences`` does not have that shape.
        """
        sequences = np.asarray(sequences, dtype=float)
        dim = self.problem.motion.control_dim
        if sequences.ndim != 3 or sequences.shape[1] < 1 or sequences.shape[2] != dim:
            raise ConfigurationError(f"sequences must have shape (B, L >= 1, {dim}), got {sequences.shape}")
        batch, length = sequences.shape[:2]
        poses = np.repeat(belief.robot_mean[None, :], batch, axis=0)
        state = np.repeat(belief.cov[None], batch, axis=0)  # covariances, at the end objectives
        landmarks = belief.landmark_means
        own = np.arange(batch, dtype=np.int64)
        weights = self._weights(belief.num_states)
        path, observed, values, kept = [], [], [], []
        for step in range(length):
            last = step + 1 == length and not covariances
            c, state = self._expand(
                poses,
                state,
                landmarks,
                own,
                sequences[:, step],
                leaf=last,
                weights=weights,
                seen=None if seen is None else seen[:, step],
            )
            poses = c.poses
            path.append(poses)
            observed.append(c.seen)
            if covariances:
                kept.append(state)
            if per_step:
                values.append(state if last else self._values(state, weights))
        objectives = state if not covariances else self._values(state, None)
        return Rollouts(
            np.stack(path, axis=1),
            np.stack(observed, axis=1),
            objectives,
            np.stack(values, axis=1) if per_step else None,
            np.stack(kept, axis=1) if covariances else None,
        )

    def rollout(self, belief: Belief, indices: Sequence[int]) -> list[tuple[Array, Array]]:
        """``(pose, P)`` after each step of one control sequence (:meth:`roll`).

        Parameters
        ----------
        belief
            The belief the sequence starts from.
        indices
            The sequence, as rows of ``U``.

        Returns
        -------
        list of tuple
            One ``(pose (3,), P (M, M))`` per step.

        Raises
        ------
        ConfigurationError
            If ``indices`` is empty or names a row ``U`` does not have.
        """
        rolled = self.roll(belief, self._controls(indices)[None], covariances=True)
        assert rolled.covariances is not None
        return list(zip(rolled.poses[0], rolled.covariances[0], strict=True))

    def evaluate(self, belief: Belief, indices: Sequence[int]) -> float:
        """Objective after the last step of one control sequence (as the search computes it),
        a float; parameters and errors as :meth:`rollout`'s."""
        return float(self.evaluate_controls(belief, self._controls(indices)[None])[0])

    def evaluate_controls(self, belief: Belief, sequences: Array, seen: Mask | None = None) -> Array:
        """``(B,)`` objectives after the last step of a batch of sequences of any controls
        ``(B, L, control_dim)``: :meth:`roll`'s ``objectives``."""
        return self.roll(belief, sequences, seen=seen).objectives

    def walk(self, pose: Array, sequences: Array) -> Array:
        """``(B, L, 3)`` the predicted poses along a batch of sequences of any controls
        ``(B, L, control_dim)`` from ``pose``, by :meth:`step` alone (no covariance)."""
        sequences = np.asarray(sequences, dtype=float)
        batch = sequences.shape[0]
        poses, own, path = (
            np.repeat(np.asarray(pose, dtype=float)[None, :], batch, axis=0),
            np.arange(batch),
            [],
        )
        for step in range(sequences.shape[1]):
            poses = self.step(poses, own, sequences[:, step])
            path.append(poses)
        return np.stack(path, axis=1)

    def tree(self, pose: Array, horizon: int) -> Iterator[Array]:
        """The predicted poses of each level of a search of ``U^horizon`` from ``pose``, the
        level's nodes in the search's order, by :meth:`step` alone, one level at a time.

        Raises
        ------
        SearchTooLargeError
            If the tree has more nodes than the engine's ``max_nodes``, before any work.
        """
        self.checked_node_count(horizon)

        def levels() -> Iterator[Array]:
            level = np.asarray(pose, dtype=float)[None, :]
            for _ in range(horizon):
                level = self.step(level, *self.level(len(level)))
                yield level

        return levels()

    def visible(self, poses: Array, points: Array, *, from_any: bool = False) -> Mask:
        """``(P, k)`` which of ``points`` (``(k, 2)``) the sensor sees from each of ``poses``
        (``(P, 3)``), in batches of poses within the engine's memory bound; with
        ``from_any``, ``(k,)`` which it sees from at least one of them."""
        points = np.reshape(np.asarray(points, dtype=float), (-1, 2))
        sensor, count = self.problem.sensor, points.shape[0]
        seen = np.zeros(count if from_any else (len(poses), count), dtype=bool)
        if count == 0:
            return seen
        batch = max(int(self.max_bytes // (8 * VISIBILITY_ARRAYS * count)), 1)
        for start in range(0, len(poses), batch):
            part = np.asarray(sensor.visible(poses[start : start + batch], points), dtype=bool)
            if from_any:
                seen |= np.any(part, axis=0)
            else:
                seen[start : start + batch] = part
        return seen

    def checked_node_count(self, horizon: int) -> int:
        """:meth:`node_count` of a search of ``U^horizon``;
        :class:`~activeslam.errors.SearchTooLargeError` above the engine's ``max_nodes``."""
        horizon = integer("horizon", horizon, minimum=1)
        nodes = self.node_count(horizon)
        if nodes > self.max_nodes:
            raise SearchTooLargeError(nodes, self.max_nodes, self.problem.controls.shape[0], horizon)
        return nodes

    @staticmethod
    def least(values: Array) -> int:
        """Index of the least of ``values`` under the search's tie rule (the first within
        :data:`TIE_TOLERANCE` of the best)."""
        best = _Best()
        best.offer(np.asarray(values, dtype=float), np.arange(len(values), dtype=float))
        return best.leaf

    def search(self, belief: Belief, horizon: int) -> SearchResult:
        """The sequence in ``U^horizon`` of least objective; ties to the lexicographic first.

        An exhaustive search of the tree (eq. 13 and 16 at every node), in chunks that keep
        its working memory under the engine's bound.

        Parameters
        ----------
        belief
            The belief at the root.
        horizon
            The search depth ``N``, at least 1.

        Returns
        -------
        SearchResult
            The best sequence, its objective and the nodes visited.

        Raises
        ------
        SearchTooLargeError
            If the tree has more nodes than the engine's ``max_nodes``, before any work.
        ConfigurationError
            If ``horizon`` is not a positive integer.
        """
        horizon = integer("horizon", horizon, minimum=1)
        self.checked_node_count(horizon)
        count = self.problem.controls.shape[0]
        n, m = belief.num_states, belief.num_landmarks
        child_bytes = 8 * (2 * n * n + 6 * m * n + 4 * m * m + 64)
        chunk = max(int(self.max_bytes // (child_bytes * horizon * count)), 1)
        landmarks = belief.landmark_means
        weights = self._weights(n)
        best = _Best()
        evaluated = 0

        def visit(poses: Array, covs: Array, prefixes: Array, depth: int) -> None:
            nonlocal evaluated
            levels = horizon - depth
            roots = 0 if weights is None else int(self.max_bytes // self._subtree_bytes(n, m, levels))
            if weights is not None and roots:
                # The whole subtree at once: one call of the models per kind and of the backend.
                below = count**levels
                for start in range(0, poses.shape[0], roots):
                    part = slice(start, start + roots)
                    values = self._subtree_values(poses[part], covs[part], landmarks, weights, levels)
                    evaluated += self.node_count(levels) * values.shape[0] // below
                    best.offer(values, (prefixes[part, None] * below + np.arange(below)).ravel())
                return
            parent_of, controls = self.level(poses.shape[0])
            leaves = (prefixes[:, None] * count + np.arange(count)).ravel()
            evaluated += parent_of.shape[0]
            last = levels == 1
            c, result = self._expand(poses, covs, landmarks, parent_of, controls, leaf=last, weights=weights)
            if last:
                best.offer(result, leaves)
                return
            for start in range(0, c.poses.shape[0], chunk):
                part = slice(start, start + chunk)
                visit(c.poses[part], result[part], leaves[part], depth + 1)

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
