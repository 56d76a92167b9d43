"""The planner checks, their edge cases and :func:`check_planner`, which runs those that
apply to a planner.

A planner check is a public ``check_*`` function registered with ``@_register("planner")``
(with ``applies=`` and ``when=`` if it holds only for some capabilities). It builds a fresh
instance per case (``_plan``) and draws its cases through ``_PlannerCases``: beliefs,
``steps_left`` and problems, after the fixed edge cases.
"""

from __future__ import annotations

import copy
import dataclasses
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np
from hypothesis import strategies as st
from hypothesis.database import ExampleDatabase

from ...belief import Belief
from ...errors import ConfigurationError
from ...lookahead import LookaheadEngine
from ...models import ROBOT_DIM
from ...planning import Objective, PlanningProblem, PlanResult, StochasticPlanner, start_run
from ...registry import Registry, default_registry
from ...specs import PlannerCapabilities
from .. import strategies
from ..numerics import (
    BATCH_TOLERANCE,
    ROLLOUT_TOLERANCE,
)
from .common import (
    CheckOutcome,
    Subject,
    _build,
    _Case,
    _Draw,
    _draw_options,
    _edge_covariance,
    _fail,
    _register,
    _run,
    _run_all,
    _subject,
    _Violation,
)

MAX_STEPS_LEFT = 4
"""Largest ``steps_left`` a planner check asks for (every one from 1 in :func:`check_every_horizon`)."""

INVALID_STEPS_LEFT: tuple[Any, ...] = (0, -1, 1.5, "2")
"""Values of ``steps_left`` a planner must refuse with an error naming ``steps_left``."""

EDGE_CONTROLS = ((1.0, -0.4), (1.0, 0.0), (1.0, 0.7))
"""``U`` of the planner checks' edge cases: three controls, asymmetric so that no blend of
them (their mean, say) is one of them."""

EDGE_BOX = ((0.5, -0.6), (1.5, 0.9))
"""``(lower, upper)``, the box of controls around :data:`EDGE_CONTROLS` in the edge cases."""


def _edge_beliefs(max_landmarks: int) -> list[Belief]:
    """The robot alone heading just below π, and three landmarks with ids that are not their
    slots, 2 m, 5 m and 9 m from a robot heading just above −π (as many as ``max_landmarks``
    allows)."""
    alone = Belief(np.array([1.0, -2.0, math.pi - strategies.NEAR_WRAP]), _edge_covariance(ROBOT_DIM, 0.01))
    landmarks = [-2.0, 0.5, 1.0, 5.0, 6.0, -7.0]
    three = Belief(
        np.array([0.0, 0.0, -math.pi + strategies.NEAR_WRAP, *landmarks]),
        _edge_covariance(ROBOT_DIM + len(landmarks), 0.01),
        (7, 2, 11),
    )
    return [belief for belief in (alone, three) if len(belief.landmark_ids) <= max_landmarks]


def _planner_edge_cases(registry: Registry, max_landmarks: int, with_steps_left: bool) -> list[_Case]:
    """Each edge belief with one step left and an unlimited sensor, and with
    :data:`MAX_STEPS_LEFT` and a 6 m range (which hides the 9 m landmark); the built-in
    unicycle and range-bearing sensor, :data:`EDGE_CONTROLS` in :data:`EDGE_BOX`."""
    motion = registry.create("motion_model", "unicycle", dt=0.5, noise_std=[0.1, 0.05])
    cases = []
    for belief in _edge_beliefs(max_landmarks):
        for steps_left, max_range in ((1, None), (MAX_STEPS_LEFT, 6.0)):
            sensor = registry.create("sensor_model", "range_bearing", max_range=max_range)
            fields: dict[str, Any] = {"belief": belief}
            if with_steps_left:
                fields["steps_left"] = steps_left
            lower, upper = map(np.array, EDGE_BOX)
            fields["problem"] = PlanningProblem(motion, sensor, np.array(EDGE_CONTROLS), lower, upper)
            cases.append(_Case(**fields))
    return cases


@dataclass(frozen=True)
class _PlannerCases:
    """Where a planner check's cases come from: the ``problems`` and ``registry`` keywords."""

    problems: st.SearchStrategy[PlanningProblem] | None
    registry: Registry | None

    def run(
        self,
        subject: Subject,
        check: str,
        prop: Callable[[_Case], object],
        draw: _Draw,
        *,
        max_landmarks: int = 3,
        with_steps_left: bool = True,
    ) -> None:
        """Run ``prop`` on the edge cases (with the default problems only) and on beliefs of 0
        to ``max_landmarks`` landmarks (ids not equal to slots), ``steps_left`` from 1 to
        :data:`MAX_STEPS_LEFT`, and problems (default: of 1 to 3 controls)."""
        registry = self.registry or default_registry()
        problems = self.problems
        edge_cases: list[_Case] = []
        if problems is None:
            problems = strategies.planning_problems(max_controls=3, registry=registry)
            edge_cases = _planner_edge_cases(registry, max_landmarks, with_steps_left)
        drawn: dict[str, st.SearchStrategy[Any]] = {
            "belief": strategies.beliefs(max_landmarks=max_landmarks, max_landmark_id=20)
        }
        if with_steps_left:
            drawn["steps_left"] = st.integers(1, MAX_STEPS_LEFT)
        drawn["problem"] = problems
        _run(subject, check, st.builds(_Case, **drawn), prop, draw, edge_cases)


def _plan(
    subject: Subject,
    belief: Belief,
    steps_left: Any,
    problem: PlanningProblem,
    rng: np.random.Generator | None = None,
) -> PlanResult:
    """A fresh instance's plan, its run started (:func:`~activeslam.planning.start_run`)
    with ``rng``, which a stochastic planner must take through ``use_rng``."""
    instance = _build(subject)
    if rng is not None and not isinstance(instance, StochasticPlanner):
        _fail("it declares stochastic=True but has no use_rng(rng) to take its random stream")
    start_run(instance, problem, np.random.default_rng(STREAM_SEED) if rng is None else rng)
    result = instance.plan(belief, steps_left, problem)
    if not isinstance(result, PlanResult):
        _fail(f"plan() returned {type(result).__name__} {result!r}, not a PlanResult")
    return result


def _result_problems(result: PlanResult, problem: PlanningProblem, capabilities: PlannerCapabilities) -> str:
    """What is wrong with a plan's shapes and bookkeeping (empty when nothing is); the
    sequence must be rows of ``U`` only for a planner that declares ``discrete``."""
    controls = problem.controls
    count, dim = controls.shape
    control = np.asarray(result.control)
    sequence = np.asarray(result.sequence)
    indices = result.sequence_indices
    if control.shape != (dim,):
        return f"control has shape {control.shape}, expected ({dim},)"
    if sequence.ndim != 2 or sequence.shape[1] != dim:
        return f"sequence has shape {sequence.shape}, expected (L, {dim})"
    length = sequence.shape[0]
    if length < 1:
        return "sequence is empty; it must hold at least the control to apply now"
    if not capabilities.discrete:
        if indices is not None:
            return f"sequence_indices is {indices!r}, but a planner with discrete=False must leave it None"
    elif not isinstance(indices, tuple) or len(indices) != length:
        return f"sequence_indices {indices!r} is not a tuple of {length} indices, one per planned control"
    elif not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < count for i in indices):
        return f"sequence_indices {indices!r} are not all row indices of U (0 to {count - 1})"
    elif not np.array_equal(sequence, controls[list(indices)]):
        return f"sequence {sequence.tolist()} is not U[sequence_indices] = {controls[list(indices)].tolist()}"
    if not np.array_equal(sequence[0], control):
        return f"sequence[0] {sequence[0].tolist()} differs from control {control.tolist()}"
    if isinstance(result.nodes, bool) or not isinstance(result.nodes, int) or result.nodes < 0:
        return f"nodes must be a non-negative int, got {result.nodes!r}"
    if (
        isinstance(result.seconds, bool)
        or not isinstance(result.seconds, int | float)
        or not (math.isfinite(result.seconds) and result.seconds >= 0.0)
    ):
        return f"seconds must be a non-negative finite number, got {result.seconds!r}"
    objective = result.objective
    if objective is None:
        if capabilities.looks_ahead:
            return "objective is None, but the planner declares looks_ahead=True"
    elif (
        isinstance(objective, bool)
        or not isinstance(objective, int | float)
        or not math.isfinite(float(objective))
    ):
        return f"objective must be a finite number or None, got {objective!r}"
    return ""


def _valid_result(subject: Subject, case: _Case, steps_left: int | None = None) -> PlanResult:
    left = case.steps_left if steps_left is None else steps_left
    result = _plan(subject, case.belief, left, case.problem)
    problem = _result_problems(result, case.problem, subject.capabilities)
    if problem:
        _fail(problem if steps_left is None else f"with steps_left={left}: {problem}")
    return result


@_register("planner")
def check_plan_result_shapes(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """``plan`` returns a PlanResult of the right shapes, a discrete planner's sequence made
    of rows of ``U``.

    ``control`` is ``(control_dim,)``; ``sequence`` is ``(L, control_dim)`` with ``L ≥ 1``
    (a planner may plan past the end of the run, as a fixed-horizon MPC does), starting
    with ``control`` and, for a planner that declares ``discrete`` (the default), equal to
    ``U[sequence_indices]`` (``sequence_indices`` is ``None`` otherwise); ``nodes`` is a non-negative int,
    ``seconds`` a non-negative number, ``objective`` a finite number (required when the
    planner looks ahead) or ``None``.
    """
    subject = _subject(planner, "planner", registry)
    _PlannerCases(problems, registry).run(
        subject,
        "check_plan_result_shapes",
        lambda case: _valid_result(subject, case),
        _Draw(max_examples, seed, database),
    )


def _discrete(subject: Subject) -> bool:
    return subject.capabilities.discrete


def _continuous(subject: Subject) -> bool:
    return not subject.capabilities.discrete


@_register("planner", applies=_discrete, when="discrete")
def check_control_in_u(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """The control to apply is exactly a row of ``U``."""
    subject = _subject(planner, "planner", registry)

    def prop(case: _Case) -> None:
        result = _plan(subject, case.belief, case.steps_left, case.problem)
        control = np.asarray(result.control)
        if not any(np.array_equal(control, row) for row in case.problem.controls):
            _fail(f"the control {control.tolist()} is not a row of U")

    _PlannerCases(problems, registry).run(
        subject, "check_control_in_u", prop, _Draw(max_examples, seed, database)
    )


@_register("planner", applies=_continuous, when="not discrete")
def check_control_in_box(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """A continuous planner's controls, the whole planned sequence, lie in the problem's box
    ``[lower, upper]`` (the kit's problems all have one around ``U``)."""
    subject = _subject(planner, "planner", registry)

    def prop(case: _Case) -> None:
        result = _plan(subject, case.belief, case.steps_left, case.problem)
        if not case.problem.in_box(np.asarray(result.sequence)):
            _fail(
                f"the sequence {np.asarray(result.sequence).tolist()} leaves the box "
                f"lower = {case.problem.lower!r}, upper = {case.problem.upper!r}"
            )

    _PlannerCases(problems, registry).run(
        subject, "check_control_in_box", prop, _Draw(max_examples, seed, database)
    )


def _snapshot(value: Any, depth: int = 3) -> Any:
    """A copy of what can be compared afterwards: arrays, and attributes ``depth`` levels down."""
    if isinstance(value, np.ndarray):
        return value.copy()
    if depth > 0 and hasattr(value, "__dict__") and not isinstance(value, type) and not callable(value):
        return {k: _snapshot(v, depth - 1) for k, v in vars(value).items()}
    try:
        return copy.deepcopy(value)
    except Exception:
        return value


def _changed(before: Any, after: Any, path: str) -> str:
    """The first place where ``after`` differs from the snapshot ``before`` (empty if none)."""
    if isinstance(before, np.ndarray):
        if not isinstance(after, np.ndarray) or not np.array_equal(before, after, equal_nan=True):
            return path
        return ""
    if isinstance(before, dict):
        if not isinstance(after, dict) or set(before) != set(after):
            return path
        for key in before:
            where = _changed(before[key], after[key], f"{path}.{key}")
            if where:
                return where
        return ""
    try:
        return "" if bool(before == after) else path
    except Exception:
        return ""


@_register("planner")
def check_inputs_not_mutated(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """``plan`` leaves the belief, the problem's ``U`` and its models as they were."""
    subject = _subject(planner, "planner", registry)

    def prop(case: _Case) -> None:
        belief, problem = case.belief, case.problem
        before = {
            "belief": _snapshot(belief),
            "problem.controls": problem.controls.copy(),
            "problem.motion": _snapshot(problem.motion),
            "problem.sensor": _snapshot(problem.sensor),
        }
        _plan(subject, belief, case.steps_left, problem)
        after = {
            "belief": _snapshot(belief),
            "problem.controls": problem.controls,
            "problem.motion": _snapshot(problem.motion),
            "problem.sensor": _snapshot(problem.sensor),
        }
        for key in before:
            where = _changed(before[key], after[key], key)
            if where:
                _fail(f"plan() changed {where}")

    _PlannerCases(problems, registry).run(
        subject, "check_inputs_not_mutated", prop, _Draw(max_examples, seed, database)
    )


def _planned(result: PlanResult) -> Any:
    """How a message names a plan: its rows of ``U``, else its controls."""
    if result.sequence_indices is not None:
        return result.sequence_indices
    return np.asarray(result.sequence).tolist()


def _not_stochastic(subject: Subject) -> bool:
    return not subject.capabilities.stochastic


@_register("planner", applies=_not_stochastic, when="not stochastic")
def check_same_input_same_plan(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """Two fresh copies of a non-stochastic planner give the same plan for the same input."""
    subject = _subject(planner, "planner", registry)

    def prop(case: _Case) -> None:
        first = _plan(subject, case.belief, case.steps_left, case.problem)
        second = _plan(subject, case.belief, case.steps_left, case.problem)
        if not np.array_equal(first.sequence, second.sequence):
            _fail(f"planned {_planned(first)}, then {_planned(second)}")
        a, b = first.objective, second.objective
        if (a is None) != (b is None) or (
            a is not None and b is not None and not math.isclose(a, b, rel_tol=BATCH_TOLERANCE)
        ):
            _fail(f"predicted objective {a!r}, then {b!r}")

    _PlannerCases(problems, registry).run(
        subject, "check_same_input_same_plan", prop, _Draw(max_examples, seed, database)
    )


def _stochastic(subject: Subject) -> bool:
    return subject.capabilities.stochastic


STREAM_SEED = 20261215
"""The seed of the generators the stochastic-planner check hands out."""


@_register("planner", applies=_stochastic, when="stochastic")
def check_same_stream_same_plan(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """A stochastic planner takes its randomness from ``use_rng``: two fresh copies handed
    generators of the same seed give the same plan."""
    subject = _subject(planner, "planner", registry)

    def prop(case: _Case) -> None:
        first, second = (
            _plan(subject, case.belief, case.steps_left, case.problem, np.random.default_rng(STREAM_SEED))
            for _ in range(2)
        )
        if not np.array_equal(first.sequence, second.sequence):
            _fail(
                f"planned {_planned(first)}, then {_planned(second)} with the same "
                "stream: does it draw from a generator of its own?"
            )

    _PlannerCases(problems, registry).run(
        subject, "check_same_stream_same_plan", prop, _Draw(max_examples, seed, database)
    )


def _objective_of(planner: Any, registry: Registry) -> tuple[Objective, str]:
    """The objective a look-ahead planner minimises, and where it came from, in words.

    Its ``objective`` attribute: an objective (or any function of covariances), or a name
    registered in ``registry``; the registry's default objective when it has none.
    """
    objective = getattr(planner, "objective", None)
    if objective is None:
        assumed = registry.objective()
        return assumed, f"{assumed.name!r}, assumed because the planner has no objective attribute"
    if isinstance(objective, str):
        return registry.create("objective", objective), f"{objective!r}, the planner's objective"
    if callable(objective):
        name = getattr(objective, "name", getattr(objective, "__name__", type(objective).__name__))
        return objective, f"{name!r}, the planner's objective"
    raise ConfigurationError(
        f"planner {getattr(planner, 'name', planner)!r}: objective must be an objective or its "
        f"registered name, got {objective!r}"
    )


def _looks_ahead(subject: Subject) -> bool:
    return subject.capabilities.looks_ahead


@_register("planner", applies=_looks_ahead, when="looks_ahead")
def check_objective_matches_rollout(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """The predicted objective equals the engine's rollout of the returned sequence.

    The objective is the planner's ``objective`` attribute (an objective, or a name
    registered in ``registry``), ``trace`` when it has none; the rollout is
    :meth:`~activeslam.lookahead.LookaheadEngine.evaluate_controls` of the returned
    sequence, by the engine class the planner plans with (its ``engine_class`` attribute, else
    :class:`~activeslam.lookahead.LookaheadEngine`).
    """
    subject = _subject(planner, "planner", registry)

    def prop(case: _Case) -> None:
        instance = _build(subject)
        start_run(instance, case.problem, np.random.default_rng(STREAM_SEED))
        result = instance.plan(case.belief, case.steps_left, case.problem)
        if not isinstance(result, PlanResult) or result.objective is None:
            _fail(f"plan() returned no predicted objective: {result!r}")
        objective, source = _objective_of(instance, registry or default_registry())
        engine_class = getattr(instance, "engine_class", LookaheadEngine)
        if not (isinstance(engine_class, type) and issubclass(engine_class, LookaheadEngine)):
            engine_class = LookaheadEngine
        engine = engine_class(case.problem, objective)
        rolled = float(
            engine.evaluate_controls(case.belief, np.asarray(result.sequence, dtype=float)[None])[0]
        )
        if not math.isclose(result.objective, rolled, rel_tol=ROLLOUT_TOLERANCE, abs_tol=ROLLOUT_TOLERANCE):
            _fail(
                f"predicted objective {result.objective!r} for {_planned(result)}, "
                f"but the engine's rollout with objective {source} gives {rolled!r}"
            )

    _PlannerCases(problems, registry).run(
        subject, "check_objective_matches_rollout", prop, _Draw(max_examples, seed, database)
    )


@_register("planner")
def check_zero_landmarks(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """A belief with no landmark in the state (the robot alone) gets a valid plan."""
    subject = _subject(planner, "planner", registry)
    _PlannerCases(problems, registry).run(
        subject,
        "check_zero_landmarks",
        lambda case: _valid_result(subject, case),
        _Draw(max_examples, seed, database),
        max_landmarks=0,
    )


@_register("planner")
def check_single_control(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """With one control in ``U`` the plan is valid, and a discrete planner's is that control
    at every step of the sequence (the box, if any, is kept)."""
    subject = _subject(planner, "planner", registry)

    def prop(case: _Case) -> None:
        problem = case.problem
        alone = dataclasses.replace(problem, controls=problem.controls[:1])
        result = _plan(subject, case.belief, case.steps_left, alone)
        wrong = _result_problems(result, alone, subject.capabilities)
        if wrong:
            _fail(wrong)
        if subject.capabilities.discrete and set(result.sequence_indices or ()) != {0}:
            _fail(f"U has one control, but sequence_indices are {result.sequence_indices}")

    _PlannerCases(problems, registry).run(
        subject, "check_single_control", prop, _Draw(max_examples, seed, database)
    )


@_register("planner")
def check_every_horizon(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """Every ``steps_left`` from 1 to 4 (:data:`MAX_STEPS_LEFT`), on one belief, gets a valid plan."""
    subject = _subject(planner, "planner", registry)

    def prop(case: _Case) -> None:
        for steps_left in range(1, MAX_STEPS_LEFT + 1):
            try:
                _valid_result(subject, case, steps_left)
            except _Violation:
                raise
            except Exception as exc:
                _fail(f"with steps_left={steps_left}: raised {type(exc).__name__}: {exc}")

    _PlannerCases(problems, registry).run(
        subject, "check_every_horizon", prop, _Draw(max_examples, seed, database), with_steps_left=False
    )


@_register("planner")
def check_invalid_input_raises(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """A ``steps_left`` that is not a positive integer raises ValueError or TypeError naming it.

    Tried: :data:`INVALID_STEPS_LEFT` (0, −1, 1.5 and ``"2"``).
    """
    subject = _subject(planner, "planner", registry)

    def prop(case: _Case) -> None:
        for bad in INVALID_STEPS_LEFT:
            instance = _build(subject)
            start_run(instance, case.problem, np.random.default_rng(STREAM_SEED))
            try:
                result = instance.plan(case.belief, bad, case.problem)
            except (ValueError, TypeError) as exc:
                if "steps_left" not in str(exc):
                    _fail(
                        f"steps_left={bad!r} raised {type(exc).__name__}({exc!r}), "
                        "which does not name steps_left"
                    )
            except Exception as exc:
                _fail(
                    f"steps_left={bad!r} raised {type(exc).__name__}({exc!r}); expected a ValueError or "
                    "TypeError naming steps_left"
                )
            else:
                planned = _planned(result) if isinstance(result, PlanResult) else result
                _fail(f"steps_left={bad!r} was accepted (planned {planned!r}) instead of raising an error")

    _PlannerCases(problems, registry).run(
        subject,
        "check_invalid_input_raises",
        prop,
        _Draw(max_examples, seed, database),
        with_steps_left=False,
    )


# ``check_one_instance_two_problems`` and its helpers: self-contained, one registration.

RUN_DECISIONS = 2
"""Decisions of each run in :func:`check_one_instance_two_problems` (``steps_left`` counting
down from the case's), enough for state kept from one decision to the next to show."""


def _run_decisions(
    instance: Any, belief: Belief, problem: PlanningProblem, steps_left: int
) -> list[PlanResult]:
    """A short run as a runner makes it: :func:`~activeslam.planning.start_run` (a stream of
    :data:`STREAM_SEED`), then up to :data:`RUN_DECISIONS` decisions from ``belief``."""
    start_run(instance, problem, np.random.default_rng(STREAM_SEED))
    decisions = []
    for left in range(steps_left, max(steps_left - RUN_DECISIONS, 0), -1):
        result = instance.plan(belief, left, problem)
        if not isinstance(result, PlanResult):
            _fail(f"plan() returned {type(result).__name__} {result!r}, not a PlanResult")
        decisions.append(result)
    return decisions


def _two_problem_edge_cases(registry: Registry) -> list[_Case]:
    """The planner edge cases in pairs: a run on three controls then on the first of them
    alone (state sized for one ``U`` meets a smaller one), and two runs on one problem object."""
    cases = _planner_edge_cases(registry, 3, with_steps_left=True)
    last = cases[-1]
    alone = dataclasses.replace(last.problem, controls=last.problem.controls[:1])
    return [
        _Case(first_belief=last.belief, first_problem=last.problem, **last.fields | {"problem": alone}),
        _Case(first_belief=cases[1].belief, first_problem=last.problem, **last.fields),
    ]


@_register("planner")
def check_one_instance_two_problems(
    planner: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> None:
    """One instance that runs one problem and then another plans the second as a fresh
    instance does: the same plans and objectives, decision by decision.

    Each run starts with :func:`~activeslam.planning.start_run`, as every runner's does; a
    planner that keeps state between decisions must drop the last run's there
    (:class:`~activeslam.planning.StartingPlanner`).
    """
    subject = _subject(planner, "planner", registry)

    def prop(case: _Case) -> None:
        reused = _build(subject)
        _run_decisions(reused, case.first_belief, case.first_problem, case.steps_left)
        again = _run_decisions(reused, case.belief, case.problem, case.steps_left)
        fresh = _run_decisions(_build(subject), case.belief, case.problem, case.steps_left)
        for k, (after, new) in enumerate(zip(again, fresh, strict=True)):
            a, b = after.objective, new.objective
            if not np.array_equal(after.sequence, new.sequence) or (
                (a is None) != (b is None)
                or (a is not None and b is not None and not math.isclose(a, b, rel_tol=BATCH_TOLERANCE))
            ):
                _fail(
                    f"decision {k} of the second run planned {_planned(after)} (objective {a!r}) after a "
                    f"run on first_problem, but {_planned(new)} (objective {b!r}) as a fresh instance: "
                    "state of the first run leaks into the second (drop it in start(problem, rng))"
                )

    registry_ = registry or default_registry()
    drawn = problems or strategies.planning_problems(max_controls=3, registry=registry_)
    beliefs = strategies.beliefs(max_landmarks=3, max_landmark_id=20)
    cases = st.builds(
        _Case,
        first_belief=beliefs,
        first_problem=drawn,
        belief=beliefs,
        steps_left=st.integers(1, MAX_STEPS_LEFT),
        problem=drawn,
    )
    _run(
        subject,
        "check_one_instance_two_problems",
        cases,
        prop,
        _Draw(max_examples, seed, database),
        _two_problem_edge_cases(registry_) if problems is None else (),
    )


def check_planner(
    planner: Any,
    *,
    expected_failed_checks: Mapping[str, str] | None = None,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
    registry: Registry | None = None,
) -> list[CheckOutcome]:
    """Run every planner check that applies to ``planner`` (a :class:`PlannerSpec` or instance).

    The capabilities come from the spec; for an instance, from its ``capabilities``
    attribute, else from the registered spec whose factory is its class, else the defaults
    (no look-ahead, not stochastic). A spec is built with no options; to check other
    options, pass an instance (each case plans on a fresh deep copy of it).

    :param expected_failed_checks: ``{check name: reason}`` of known failures; they are
        reported, not raised, and one that passes is an error.
    :param max_examples: hypothesis examples per check (default: the active profile's).
    :param seed: the seed of hypothesis's draw (default: random, or the profile's
        derandomised draw).
    :param database: a hypothesis example database to keep failing cases in (default:
        none, so nothing is written).
    :param problems: a strategy of planning problems (default
        :func:`~activeslam.testing.strategies.planning_problems`, and fixed edge cases), for
        planners of other models.
    :param registry: where names are looked up: the capabilities of an instance, a
        planner's objective given by name, the default problems' models (default: the
        default registry).
    :returns: the outcome of every check that ran.
    :raises ConformanceError: listing every unexpected failure.
    """
    options = {**_draw_options(max_examples, seed, database), "problems": problems, "registry": registry}
    return _run_all(planner, "planner", expected_failed_checks, options)
