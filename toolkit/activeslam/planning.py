"""What a planner is given and what it returns."""

from __future__ import annotations

from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Protocol, runtime_checkable

import numpy as np

from .belief import Belief
from .errors import ConfigurationError
from .metrics import DEFAULT_PRIOR_STD, MAX_PRIOR_STD
from .models import Array, MotionModel, SensorModel
from .options import real_number


def check_box(controls: Array, lower: Array, upper: Array) -> None:
    """:class:`ConfigurationError`, naming the field, unless ``lower ≤ upper`` holds
    entrywise and every row of ``controls`` lies in the box ``[lower, upper]``."""
    empty = np.flatnonzero(lower > upper)
    if empty.size:
        i = int(empty[0])
        raise ConfigurationError(
            f"controls.lower[{i}] = {lower[i]:g} is above controls.upper[{i}] = {upper[i]:g}: "
            "the box is empty"
        )
    outside = np.flatnonzero(np.any((controls < lower) | (controls > upper), axis=1))
    if outside.size:
        row = int(outside[0])
        raise ConfigurationError(
            f"controls: the control set's row {row}, {controls[row].tolist()}, lies outside the box "
            f"controls.lower = {lower.tolist()}, controls.upper = {upper.tolist()}"
        )


def checked_bounds(bounds: Any) -> Array:
    """``bounds`` as a read-only ``(2, 2)`` array ``[[x_min, y_min], [x_max, y_max]]``;
    :class:`ConfigurationError` unless it has that shape, finite entries and
    ``x_min < x_max``, ``y_min < y_max``."""
    try:
        array = np.array(bounds, dtype=float)
    except (TypeError, ValueError):
        array = np.empty(0)
    if array.shape != (2, 2) or not np.all(np.isfinite(array)):
        raise ConfigurationError(
            f"world.bounds must be [[x_min, y_min], [x_max, y_max]] of finite numbers, got {bounds!r}"
        )
    if not np.all(array[0] < array[1]):
        raise ConfigurationError(
            f"world.bounds = {array.tolist()} is empty: it must be [[x_min, y_min], [x_max, y_max]] "
            "with x_min < x_max and y_min < y_max"
        )
    array.flags.writeable = False
    return array


@dataclass(frozen=True, eq=False)
class Route:
    """A route given with the world (a scenario's ``[route]``): the waypoints a route
    follower visits when given none of its own, how often, and when one counts as reached."""

    waypoints: Array
    """``(k ≥ 1, 2)`` the ``[x, y]`` points [m], in order."""
    loops: int | None = None
    """Passes over the waypoints, after which the last is kept; ``None``: for ever."""
    reach: float | None = None
    """Distance [m] within which a waypoint counts as reached; ``None``: the follower's own."""


@dataclass(frozen=True, eq=False)
class PlanningProblem:
    """The models, the finite control set ``U`` (``(c, control_dim)``) a planner uses and,
    optionally, a box ``[lower, upper]`` of feasible controls around ``U`` for planners that
    choose controls outside ``U`` and the world's bounds for planners that cover or
    explore the world."""

    motion: MotionModel
    sensor: SensorModel
    controls: Array
    lower: Array | None = None
    """``(control_dim,)`` lower corner of the box of controls, or ``None`` (no box)."""
    upper: Array | None = None
    """``(control_dim,)`` upper corner, given with ``lower``."""
    bounds: Array | None = None
    """``[[x_min, y_min], [x_max, y_max]]`` of the world [m] (a scenario's ``[world]
    bounds`` or their default), or ``None`` where unknown."""
    prior_std: float = DEFAULT_PRIOR_STD
    """How uncertain [m, per coordinate] a landmark not yet mapped is taken to be (a
    scenario's ``[world] prior_std``), for planners that expect landmarks where none has
    been seen yet."""
    route: Route | None = None
    """The world's route (a scenario's ``[route]``), for route followers given none of
    their own; ``None``: none."""
    max_distance: float | None = None
    """The run's travel budget [m] (a scenario's ``[run] max_distance``): the run ends once
    the robot has travelled that far, whatever ``steps_left`` says, for planners that pace
    their work over the run; ``None``: none."""

    def __post_init__(self) -> None:
        if self.max_distance is not None:
            budget = real_number("run.max_distance", self.max_distance, strictly_positive=True)
            object.__setattr__(self, "max_distance", budget)
        controls = np.array(self.controls, dtype=float)
        dim = self.motion.control_dim
        if controls.ndim != 2 or controls.shape[0] < 1 or (controls.shape[1] != dim):
            raise ValueError(f"controls must have shape (c >= 1, {dim}), got {controls.shape}")
        controls.flags.writeable = False
        object.__setattr__(self, "controls", controls)
        if self.bounds is not None:
            object.__setattr__(self, "bounds", checked_bounds(self.bounds))
        prior_std = real_number("world.prior_std", self.prior_std, minimum=0.0, maximum=MAX_PRIOR_STD)
        object.__setattr__(self, "prior_std", prior_std)
        if (self.lower is None) != (self.upper is None):
            raise ConfigurationError("controls: give both lower and upper for a box of controls, or neither")
        if self.lower is None or self.upper is None:
            return
        corners = []
        for name, corner in (("lower", self.lower), ("upper", self.upper)):
            array = np.array(corner, dtype=float)
            if array.shape != (dim,) or not np.all(np.isfinite(array)):
                raise ConfigurationError(f"controls.{name} must be {dim} finite numbers, got {corner!r}")
            array.flags.writeable = False
            corners.append(array)
        check_box(controls, *corners)
        object.__setattr__(self, "lower", corners[0])
        object.__setattr__(self, "upper", corners[1])

    @property
    def box(self) -> tuple[Array, Array] | None:
        """``(lower, upper)`` of the box of controls, or ``None``."""
        if self.lower is None or self.upper is None:
            return None
        return self.lower, self.upper

    def in_box(self, controls: Array) -> bool:
        """Whether every control of ``controls`` (``(..., control_dim)``) lies in the box
        (``False`` without a box)."""
        box, array = self.box, np.asarray(controls, dtype=float)
        if box is None or array.shape[-1:] != box[0].shape:
            return False
        return bool(np.all((box[0] <= array) & (array <= box[1])))


@dataclass(frozen=True, eq=False)
class PlanResult:
    """A planner's decision: the control to apply now and the plan behind it."""

    control: Array
    """The control to apply at this step: a row of ``U`` for a discrete planner, a point of
    the problem's box for a continuous one."""
    sequence: Array
    """The planned controls ``(L, control_dim)``, ``sequence[0] == control``."""
    sequence_indices: tuple[int, ...] | None
    """Row indices of ``sequence`` in ``U``; ``None`` when the sequence is not made of rows
    of ``U`` (a planner's that chooses inside the box)."""
    objective: float | None
    """Predicted objective after the last planned step, or ``None`` if not predicted."""
    nodes: int
    """Predicted filter steps evaluated to reach the decision."""
    seconds: float
    """Wall-clock time of the decision."""
    details: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    """Planner-specific figures of the decision (the search's own counts, say), JSON-ready;
    ``activeslam plan --json`` adds them to its record."""

    @classmethod
    def from_indices(
        cls,
        problem: PlanningProblem,
        indices: tuple[int, ...],
        *,
        objective: float | None,
        nodes: int,
        seconds: float,
        details: Mapping[str, Any] | None = None,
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
        details
            Planner-specific figures of the decision (:attr:`details`).
        """
        sequence = problem.controls[list(indices)]
        return cls(
            sequence[0].copy(),
            sequence,
            tuple(int(i) for i in indices),
            objective,
            nodes,
            seconds,
            MappingProxyType(dict(details or {})),
        )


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

    Optional part of the protocol. :func:`start_run`, which every runner calls before the
    first decision, calls :meth:`use_rng` (in :func:`~activeslam.simulate.simulate`, on its
    private copy of the planner, with a stream derived from the run's seed, independent of
    the run's noise), so runs differ by seed and repeat bit for bit.
    """

    def use_rng(self, rng: np.random.Generator) -> None:
        """Draw from ``rng`` from now on."""
        ...


@runtime_checkable
class ProblemCheckingPlanner(Planner, Protocol):
    """A planner whose options depend on the problem (a row of ``U`` it is told to apply, say).

    Optional part of the protocol: a sweep file is checked whole before anything runs, and
    :meth:`check_problem` lets it refuse, with one line naming the planner and scenario,
    options that every run on that scenario would fail with.
    """

    def check_problem(self, problem: PlanningProblem) -> None:
        """Raise :class:`~activeslam.errors.ConfigurationError` if the planner cannot plan
        ``problem``."""
        ...


@runtime_checkable
class RunCheckingPlanner(Planner, Protocol):
    """A planner that can tell from the problem and the run's length alone that every run
    would fail: a search at the first decision over the engine's ``max_nodes``, a grid too
    fine for the world.

    Optional part of the protocol, as :class:`ProblemCheckingPlanner` is: a sweep file's
    reader calls :meth:`check_run` for each scenario and run length, so that a combination
    that can only fail is refused in one line before anything runs.
    """

    def check_run(self, problem: PlanningProblem, steps: int) -> None:
        """Raise :class:`~activeslam.errors.ConfigurationError` if a run of ``steps`` steps
        on ``problem`` cannot but fail."""
        ...


@runtime_checkable
class StartingPlanner(Planner, Protocol):
    """A planner that keeps state between the decisions of one run.

    Optional part of the protocol. Every runner (:func:`~activeslam.simulate.simulate`, and
    so the sweeps and the CLI's runs, and the conformance kit) calls :func:`start_run`
    before a run's first decision, which calls :meth:`start`: whatever the planner kept
    from an earlier run is dropped there, so one instance that runs one problem and then
    another plans the second as a fresh instance would (the kit's
    ``check_one_instance_two_problems``). A planner without it keeps no per-run state.
    """

    def start(self, problem: PlanningProblem, rng: np.random.Generator) -> None:
        """Begin a run on ``problem``; ``rng`` is the run's planner stream (as
        :meth:`StochasticPlanner.use_rng` is handed)."""
        ...


def start_run(planner: Planner, problem: PlanningProblem, rng: np.random.Generator) -> None:
    """Make ``planner`` ready for a run on ``problem``: hand a
    :class:`StochasticPlanner` its stream ``rng``, then :meth:`~StartingPlanner.start` a
    :class:`StartingPlanner`. What every runner calls before the first decision."""
    if isinstance(planner, StochasticPlanner):
        planner.use_rng(rng)
    if isinstance(planner, StartingPlanner):
        planner.start(problem, rng)


@dataclass(eq=False)
class PlannerRun:
    """What a planner keeps for one run: the problem it was started for, and in a
    subclass, whatever else it carries from one decision to the next."""

    problem: PlanningProblem


class PerRunState(ABC):
    """A planner whose per-run state lives in one :class:`PlannerRun`, made by
    :meth:`new_run` when a run starts.

    The built-in planners that keep state derive from it, so that what a planner carries
    between decisions is the fields of its ``PlannerRun`` subclass, nowhere else. A
    decision for a problem the planner was not started for (a caller that plans without
    :func:`start_run`) starts a run for it first.
    """

    _run: PlannerRun | None = None
    """This run's state (set on the instance by :meth:`start`)."""

    @abstractmethod
    def new_run(self, problem: PlanningProblem) -> PlannerRun:
        """The state of a run on ``problem`` before its first decision."""

    def start(self, problem: PlanningProblem, rng: np.random.Generator | None = None) -> None:
        """Begin a run on ``problem``: drop the last run's state, make this one's."""
        self._run = self.new_run(problem)

    @property
    def current_run(self) -> PlannerRun | None:
        """The state of the run under way, ``None`` before the first."""
        return self._run

    def _state(self, problem: PlanningProblem) -> Any:
        """The state of the run on ``problem``, started here if it is not the current one
        (typed by each planner's ``run_for``)."""
        if self._run is None or self._run.problem is not problem:
            self.start(problem)
        return self._run
