"""What a planner is given and what it returns."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

from .belief import Belief
from .models import Array, MotionModel, SensorModel


@dataclass(frozen=True, eq=False)
class PlanningProblem:
    """The models and the finite control set ``U`` (``(c, control_dim)``) a planner uses."""

    motion: MotionModel
    sensor: SensorModel
    controls: Array

    def __post_init__(self) -> None:
        controls = np.array(self.controls, dtype=float)
        if controls.ndim != 2 or controls.shape[0] < 1 or (controls.shape[1] != self.motion.control_dim):
            raise ValueError(
                f"controls must have shape (c >= 1, {self.motion.control_dim}), got {controls.shape}"
            )
        controls.flags.writeable = False
        object.__setattr__(self, "controls", controls)


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planner's decision: the control to apply now and the plan behind it."""

    control: Array
    """The control to apply at this step, a row of ``U``."""
    sequence: Array
    """The planned controls ``(L, control_dim)``, ``sequence[0] == control``."""
    sequence_indices: tuple[int, ...]
    """Row indices of ``sequence`` in ``U``."""
    objective: float | None
    """Predicted objective after the last planned step, or ``None`` if not predicted."""
    nodes: int
    """Predicted filter steps evaluated to reach the decision."""
    seconds: float
    """Wall-clock time of the decision."""

    @classmethod
    def from_indices(
        cls,
        problem: PlanningProblem,
        indices: tuple[int, ...],
        *,
        objective: float | None,
        nodes: int,
        seconds: float,
    ) -> PlanResult:
        """A result whose sequence is the rows ``indices`` of the problem's ``U``.

        Parameters
        ----------
        problem
            The problem planned for.
        indices
            The planned sequence as rows of ``U``; the first is the control to apply.
        objective
            The predicted objective after the last step, or ``None``.
        nodes
            Predicted filter steps evaluated.
        seconds
            Wall-clock time of the decision.
        """
        sequence = problem.controls[list(indices)]
        return cls(sequence[0].copy(), sequence, tuple(int(i) for i in indices), objective, nodes, seconds)


@runtime_checkable
class Objective(Protocol):
    """A scalar cost of covariance matrices that planners minimise; lower is better."""

    name: str

    def __call__(self, covs: Array) -> Array:
        """Costs ``(...)`` of covariances ``(..., n, n)``.

        Parameters
        ----------
        covs
            A batch of symmetric positive semi-definite covariances, ``(..., n, n)``.

        Returns
        -------
        Array
            One cost per covariance, ``(...)``; lower is better, and a larger covariance
            (in the Loewner order) never costs less.
        """
        ...


@runtime_checkable
class DiagonalObjective(Objective, Protocol):
    """An objective linear in the diagonal of ``P``: ``f(P) = w · diag(P)`` (the trace family).

    Optional: an objective that has :meth:`diagonal_weights` lets the look-ahead engine
    evaluate the leaves of its search tree without forming their covariances, which is
    several times faster. The conformance kit checks that the weights reproduce the
    objective (``check_objective_diagonal_weights``).
    """

    def diagonal_weights(self, num_states: int) -> Array | None:
        """``w`` of shape ``(num_states,)`` with ``f(P) = w · diag(P)`` for every ``P`` of that
        size, or ``None`` where the objective is not of that form (the engine then forms ``P``)."""
        ...


@runtime_checkable
class Planner(Protocol):
    """Chooses the next control; must not mutate its arguments."""

    name: str

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """The decision at a step with ``steps_left`` steps of the horizon remaining.

        Parameters
        ----------
        belief
            The current estimate (read-only).
        steps_left
            Steps of the run still to go, including this one (``N − k``), at least 1.
        problem
            The models and the control set ``U``.

        Returns
        -------
        PlanResult
            The control to apply now (a row of ``U``), the planned sequence and its
            predicted objective.

        Raises
        ------
        ValueError
            If ``steps_left`` is not a positive integer (or :class:`TypeError`; the
            conformance kit's ``check_invalid_input_raises`` holds every planner to it).
        """
        ...


@runtime_checkable
class StochasticPlanner(Planner, Protocol):
    """A planner that samples: it draws every random number from the generator it is given.

    Optional part of the protocol. :func:`~activeslam.simulate.simulate` calls
    :meth:`use_rng` on its private copy of the planner before the first decision, with a
    stream derived from the run's seed (independent of the run's noise), so runs differ by
    seed and repeat bit for bit.
    """

    def use_rng(self, rng: np.random.Generator) -> None:
        """Draw from ``rng`` from now on."""
        ...


@runtime_checkable
class ProblemCheckingPlanner(Planner, Protocol):
    """A planner whose options depend on the problem (``circular``'s row of ``U``, say).

    Optional part of the protocol: a sweep file is checked whole before anything runs, and
    :meth:`check_problem` lets it refuse, with one line naming the planner and scenario,
    options that every run on that scenario would fail with.
    """

    def check_problem(self, problem: PlanningProblem) -> None:
        """Raise :class:`~activeslam.errors.ConfigurationError` if the planner cannot plan
        ``problem``."""
        ...
