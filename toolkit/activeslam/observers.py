"""Observers of a closed-loop run: what :func:`~activeslam.simulate.simulate` records, step by step.

In the spirit of filterpy's ``Saver``, which records a filter's attributes without the
filter knowing, ``simulate`` knows no series: it shows every observer the run once as it
starts (:meth:`Observer.start`), then each step ``k = 0 … N`` after the filter's update
at ``k`` and before the decision at ``k`` (:meth:`Observer.observe`), and at the end
collects what each recorded (:meth:`Observer.results`) into :attr:`Run.series
<activeslam.simulate.Run.series>` by name.

**How a new per-step series is recorded.** Subclass :class:`PerStep` with a ``name`` and
a :meth:`~PerStep.value` of each :class:`Step` (the run's scenario is at hand as
``self.run.scenario``), and add the class to :data:`STANDARD_SERIES`: every run then
records it, ``simulate --json`` gives it by name, and with ``kept = True`` a study keeps
it too (:attr:`RunSummary.series <activeslam.runs.RunSummary.series>`; the store holds
every kept series by name in one JSON column, so a new series needs no schema change).
An observer that is not for every run (greedy's regret,
:class:`~activeslam.lookahead_value.RegretRecorder`; a callback, :class:`OnStep`) is
passed to ``simulate(..., observers=[...])`` instead.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from typing import Any, ClassVar, Protocol, runtime_checkable

import numpy as np

from . import metrics
from .belief import Belief
from .errors import ConfigurationError
from .models import Array
from .planning import Planner, PlanningProblem
from .scenario import Scenario


@dataclass(frozen=True, eq=False)
class RunStart:
    """What an observer is told of a run before its first step."""

    scenario: Scenario
    problem: PlanningProblem
    """The problem the planner plans (the scenario's, one object for the run)."""
    planner: Planner | None
    """The run's private copy of the planner (to read, never to call or change); ``None``
    when the controls come from outside (an agent driving a
    :class:`~activeslam.simulate.ClosedLoop`)."""
    steps: int
    """The run length ``N``."""
    seed: int


@dataclass(frozen=True, eq=False)
class Step:
    """The run at step ``k``: after the filter's update at ``k``, before the decision at ``k``."""

    k: int
    steps_left: int
    """``N − k``: the decisions still to come (0 at the last step)."""
    belief: Belief
    """The filter's estimate ``P_k|k`` (read-only)."""
    true_pose: Array
    """``(3,)`` the robot's true pose."""


@runtime_checkable
class Observer(Protocol):
    """Watches a run step by step and hands back what it recorded, by name."""

    def start(self, run: RunStart) -> None:
        """Forget any earlier run and get ready for ``run``."""
        ...

    def observe(self, step: Step) -> None:
        """Record what is wanted of ``step`` (called for ``k = 0 … N`` in order)."""
        ...

    def results(self) -> Mapping[str, Any]:
        """What was recorded, by series name (names are unique among a run's observers)."""
        ...


class PerStep:
    """An observer of one value at every step ``k = 0 … N``: the series ``name``, an array
    whose first axis is the step.

    A subclass gives ``name`` and :meth:`value`; ``dtype`` is that of the array, and
    ``kept`` whether studies keep the series (then it must be one finite number, or NaN,
    per step: the store's JSON keeps it as a list of numbers or ``null``)."""

    name: ClassVar[str]
    dtype: ClassVar[type] = float
    kept: ClassVar[bool] = False
    run: RunStart
    """The run being observed (set by :meth:`start`)."""

    def __init__(self) -> None:
        self._values: list[Any] = []

    def start(self, run: RunStart) -> None:
        """Keep ``run`` and forget the values of an earlier one."""
        self.run, self._values = run, []

    def observe(self, step: Step) -> None:
        """Append :meth:`value` of ``step``."""
        self._values.append(self.value(step))

    def value(self, step: Step) -> Any:
        """The series' value at ``step``."""
        raise NotImplementedError

    def results(self) -> dict[str, Array]:
        """``{name: array}`` of the values, step by step."""
        return {self.name: np.array(self._values, dtype=self.dtype)}


class TruePoses(PerStep):
    """``(N+1, 3)`` the robot's true poses."""

    name = "true_poses"

    def value(self, step: Step) -> Array:
        return step.true_pose


class EstimatedPoses(PerStep):
    """``(N+1, 3)`` the estimated robot poses."""

    name = "est_poses"

    def value(self, step: Step) -> Array:
        return step.belief.robot_mean


class RobotCovariances(PerStep):
    """``(N+1, 3, 3)`` the pose covariance blocks."""

    name = "robot_covs"

    def value(self, step: Step) -> Array:
        return step.belief.robot_cov


class Traces(PerStep):
    """``(N+1,)`` ``trace(P_k|k)``."""

    name = "trace"

    def value(self, step: Step) -> float:
        return step.belief.trace


class StateCounts(PerStep):
    """``(N+1,)`` the number of states ``M`` of the belief."""

    name = "states"
    dtype = int

    def value(self, step: Step) -> int:
        return step.belief.num_states


class MappedPerStep(PerStep):
    """``(N+1,)`` the world's landmarks in the belief (spurious ones not counted): how the
    map grew, for coverage over time."""

    name = "mapped_per_step"
    dtype = int
    kept = True

    def value(self, step: Step) -> int:
        return metrics.mapped_count(step.belief, self.run.scenario.num_landmarks)


class Travelled(PerStep):
    """``(N+1,)`` the distance [m] travelled along the true path by each step
    (:func:`~activeslam.metrics.travelled`): the x axis on which exploration is compared
    at equal distance, as EM-exploration (Wang and Englot, ISRR 2017) plots it."""

    name = "travelled"
    kept = True

    def value(self, step: Step) -> Array:
        return step.true_pose

    def results(self) -> dict[str, Array]:
        """``{name: distances}``, from the true poses of every step."""
        return {self.name: metrics.travelled(np.array(self._values))}


class WorldUncertaintyPerStep(PerStep):
    """``(N+1,)`` :func:`~activeslam.metrics.world_uncertainty` of the belief at each step."""

    name = "world_uncertainty_per_step"
    kept = True

    def value(self, step: Step) -> float:
        scenario = self.run.scenario
        return metrics.world_uncertainty(step.belief, scenario.num_landmarks, scenario.prior_std)


class WorldErrorPerStep(PerStep):
    """``(N+1,)`` :func:`~activeslam.metrics.world_error` of the belief at each step, against
    the truth: what :class:`WorldUncertaintyPerStep` believes, as it is."""

    name = "world_error_per_step"
    kept = True

    def value(self, step: Step) -> float:
        scenario = self.run.scenario
        return metrics.world_error(step.belief, scenario.landmarks, scenario.prior_std)


STANDARD_SERIES: tuple[type[PerStep], ...] = (
    TruePoses,
    EstimatedPoses,
    RobotCovariances,
    Traces,
    StateCounts,
    MappedPerStep,
    Travelled,
    WorldUncertaintyPerStep,
    WorldErrorPerStep,
)
"""The per-step series every run records (:attr:`Run.series
<activeslam.simulate.Run.series>`): add a :class:`PerStep` here to record a new one."""

KEPT_SERIES: tuple[str, ...] = tuple(kind.name for kind in STANDARD_SERIES if kind.kept)
"""The names of the standard series that studies keep (and the store holds)."""


class OnStep:
    """Calls ``callback(k, belief)`` with the belief at every step ``k = 0 … N`` (e.g. to
    keep them for :func:`activeslam.plot.animate`); records nothing."""

    def __init__(self, callback: Callable[[int, Belief], None]) -> None:
        self.callback = callback

    def start(self, run: RunStart) -> None:
        """Nothing to prepare."""

    def observe(self, step: Step) -> None:
        """Call the callback."""
        self.callback(step.k, step.belief)

    def results(self) -> dict[str, Any]:
        """Nothing recorded."""
        return {}


def checked_observers(observers: Sequence[Any]) -> tuple[Observer, ...]:
    """``observers`` as a tuple; :class:`ConfigurationError` unless it is a list or tuple,
    naming the first that is no :class:`Observer`."""
    if not isinstance(observers, list | tuple):
        raise ConfigurationError(f"observers must be a list of Observers, got {observers!r}")
    for i, observer in enumerate(observers):
        if not isinstance(observer, Observer):
            raise ConfigurationError(
                f"observers[{i}] must be an Observer (start, observe and results), got {observer!r}"
            )
    return tuple(observers)


def collected(observers: Sequence[Observer]) -> dict[str, Any]:
    """Every observer's results in one mapping; :class:`ConfigurationError` naming a series
    that two observers record."""
    series: dict[str, Any] = {}
    for observer in observers:
        for name, values in observer.results().items():
            if name in series:
                raise ConfigurationError(f"two observers of the run record a series named {name!r}")
            series[name] = values
    return series


def json_series(values: Array) -> list[Any]:
    """A kept series as JSON: a list with ``None`` where a value is not finite."""
    return [v if not isinstance(v, float) or math.isfinite(v) else None for v in np.asarray(values).tolist()]
