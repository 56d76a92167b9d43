"""The conformance kit: property checks every planner, model and objective must pass.

Modelled on scikit-learn's ``check_estimator``. Each property is a public ``check_*``
function taking a component (its spec, or a built instance) that returns ``None`` or raises
:class:`ConformanceError` naming the component, the property and the smallest
counter-example hypothesis found. The checks that apply to a component are chosen from its
kind and declared capabilities:

- :func:`check_planner`, :func:`check_motion_model`, :func:`check_sensor_model` and
  :func:`check_objective` run every check that applies and report them together;
- :func:`parametrize_with_checks` makes one pytest test per (component, check);
- known failures are data: ``expected_failed_checks={check_name: reason}``.

Properties are drawn with hypothesis under the active settings profile (the derandomised
``ci`` profile when ``CI`` is set), with ``deadline=None``; ``max_examples`` overrides the
profile's example count.
"""

from __future__ import annotations

import copy
import functools
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from hypothesis import HealthCheck, Phase, given, settings
from hypothesis import strategies as st
from hypothesis.errors import Flaky, HypothesisException
from hypothesis.extra import numpy as hnp
from numpy.typing import NDArray

from ..belief import Belief
from ..errors import ConfigurationError
from ..lookahead import LookaheadEngine
from ..models import LANDMARK_DIM, ROBOT_DIM, Array, MotionModel, SensorModel
from ..planning import Objective, PlanningProblem, PlanResult
from ..registry import default_registry
from ..specs import ComponentSpec, PlannerCapabilities, PlannerSpec
from . import strategies
from .numerics import (
    BATCH_TOLERANCE,
    JACOBIAN_TOLERANCE,
    MONOTONE_TOLERANCE,
    ROLLOUT_TOLERANCE,
    ROUND_TRIP_TOLERANCE,
    is_psd,
    is_symmetric,
    numerical_jacobian,
    wrapped_heading_difference,
)

__all__ = [
    "Check",
    "CheckOutcome",
    "ConformanceError",
    "check_control_in_u",
    "check_every_horizon",
    "check_inputs_not_mutated",
    "check_invalid_input_raises",
    "check_inverse_jacobians_match_finite_differences",
    "check_inverse_observation_round_trip",
    "check_motion_batch_matches_single",
    "check_motion_jacobians_match_finite_differences",
    "check_motion_model",
    "check_motion_noise_cov_symmetric_psd",
    "check_motion_step_conventions",
    "check_objective",
    "check_objective_batch_matches_single",
    "check_objective_loewner_monotone",
    "check_objective_matches_rollout",
    "check_objective_shapes",
    "check_plan_result_shapes",
    "check_planner",
    "check_same_input_same_plan",
    "check_sensor_batch_matches_single",
    "check_sensor_jacobians_match_finite_differences",
    "check_sensor_model",
    "check_sensor_noise_cov_symmetric_psd",
    "check_single_control",
    "check_visibility_consistent_with_inverse",
    "check_zero_landmarks",
    "checks_for",
    "parametrize_with_checks",
    "registered_checks",
]

KINDS = ("planner", "motion_model", "sensor_model", "objective")
"""Component kinds, as in :data:`activeslam.registry.HOOK_OF_KIND`."""

MAX_STEPS_LEFT = 4
"""Largest ``steps_left`` a planner check asks for (every one from 1 in :func:`check_every_horizon`)."""

INVALID_STEPS_LEFT: tuple[Any, ...] = (0, -1, 1.5, "2")
"""Values of ``steps_left`` a planner must refuse with an error naming ``steps_left``."""

DEFAULT_OBJECTIVE = "trace"
"""Objective assumed for a look-ahead planner that does not expose its own ``objective``."""


# --------------------------------------------------------------------------------------
# Errors and outcomes


class ConformanceError(AssertionError):
    """A component broke a property: names the component, the check(s) and a counter-example."""

    def __init__(
        self,
        component: str,
        checks: tuple[str, ...],
        message: str,
        counterexample: str | None = None,
    ) -> None:
        self.component = component
        """Which component, e.g. ``planner 'greedy'``."""
        self.checks = checks
        """The failing checks by name."""
        self.message = message
        """What property was broken, and how."""
        self.counterexample = counterexample
        """The smallest input hypothesis found that breaks it, as text (or ``None``)."""
        text = f"{component} fails {', '.join(checks)}: {message}"
        if counterexample:
            text += "\nsmallest counter-example found:\n" + _indent(counterexample)
        super().__init__(text)


@dataclass(frozen=True)
class CheckOutcome:
    """How one check went for one component, as :func:`check_planner` and friends report."""

    check: str
    status: Literal["passed", "expected failure"]
    detail: str = ""
    """The failure's message for an expected failure, empty when passed."""


def _indent(text: str) -> str:
    return "\n".join("  " + line for line in text.splitlines())


class _Violation(Exception):
    """Raised inside a property: the case broke it, for the reason given."""


class _Falsified(Exception):
    """A property failed on ``case``; carries the text hypothesis's final replay produced."""

    def __init__(self, message: str, case: str) -> None:
        super().__init__(message)
        self.message = message
        self.case = case


# --------------------------------------------------------------------------------------
# What is being checked


@dataclass(frozen=True)
class _Subject:
    kind: str
    name: str
    make: Callable[[], Any]
    capabilities: PlannerCapabilities

    @property
    def label(self) -> str:
        return f"{self.kind.replace('_', ' ')} {self.name!r}"


def _kind_of_instance(component: Any) -> str | None:
    if callable(getattr(component, "plan", None)):
        return "planner"
    if isinstance(component, SensorModel):
        return "sensor_model"
    if isinstance(component, MotionModel):
        return "motion_model"
    if isinstance(component, Objective):
        return "objective"
    return None


def _registered_capabilities(instance: Any) -> PlannerCapabilities:
    """The capabilities of ``instance``: its own, else its registered spec's, else the defaults.

    A registered spec counts only if its factory is the instance's own class.
    """
    own = getattr(instance, "capabilities", None)
    if isinstance(own, PlannerCapabilities):
        return own
    name = getattr(instance, "name", None)
    found = default_registry().components("planner").get(name) if isinstance(name, str) else None
    if found is not None and found.spec.factory is type(instance) and isinstance(found.spec, PlannerSpec):
        return found.spec.capabilities
    return PlannerCapabilities()


def _subject(component: Any, kind: str | None = None) -> _Subject:
    """Normalise a spec or an instance; ``kind`` is the one the caller needs, if any."""
    if isinstance(component, _Subject):
        subject = component
    elif isinstance(component, ComponentSpec):
        capabilities = component.capabilities if isinstance(component, PlannerSpec) else PlannerCapabilities()
        subject = _Subject(component.kind, component.name, component.factory, capabilities)
    else:
        found = _kind_of_instance(component)
        if found is None and kind == "objective" and callable(component):
            found = "objective"
        if found is None:
            raise TypeError(
                "a component must be a spec (PlannerSpec, MotionModelSpec, SensorModelSpec, "
                "ObjectiveSpec) or a planner, motion model, sensor model or objective; "
                f"got {component!r}"
            )
        name = getattr(component, "name", None)
        capabilities = _registered_capabilities(component) if found == "planner" else PlannerCapabilities()
        subject = _Subject(
            found,
            name if isinstance(name, str) else type(component).__name__,
            functools.partial(copy.deepcopy, component),
            capabilities,
        )
    if kind is not None and subject.kind != kind:
        raise TypeError(f"this check needs a {kind.replace('_', ' ')}, got {subject.label}")
    return subject


def _build(subject: _Subject) -> Any:
    try:
        return subject.make()
    except Exception as exc:
        raise ConformanceError(
            subject.label,
            ("construction",),
            f"building it with no options raised {type(exc).__name__}: {exc}; "
            "pass an instance built with the options it needs",
        ) from exc


# --------------------------------------------------------------------------------------
# Running a property under hypothesis


def _settings(max_examples: int | None) -> settings:
    current = settings()
    options: dict[str, Any] = {
        # The explain phase re-runs the minimal case many times to annotate it; the kit
        # prints the case itself, so it is skipped (it dominated the time of a failure).
        "phases": tuple(phase for phase in current.phases if phase != Phase.explain),
        "deadline": None,
        "report_multiple_bugs": False,
        "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
    }
    if max_examples is not None:
        if isinstance(max_examples, bool) or not isinstance(max_examples, int) or max_examples < 1:
            raise ConfigurationError(f"max_examples must be a positive integer, got {max_examples!r}")
        options["max_examples"] = max_examples
    return settings(current, **options)


def _run(
    subject: _Subject,
    check: str,
    cases: st.SearchStrategy[Any],
    prop: Callable[[Any], object],
    max_examples: int | None,
) -> None:
    """Run ``prop`` on drawn cases; a failure becomes a :class:`ConformanceError`."""

    def test(case: Any) -> None:
        try:
            prop(case)
        except _Violation as violation:
            raise _Falsified(str(violation), _describe(case)) from None
        except HypothesisException:
            raise
        except Exception as exc:
            raise _Falsified(f"raised {type(exc).__name__}: {exc}", _describe(case)) from exc

    # A distinct name per (check, component) keeps hypothesis's example database apart.
    test.__name__ = test.__qualname__ = f"{check}__{subject.kind}__{subject.name}"
    runner = settings(_settings(max_examples))(given(cases)(test))
    try:
        runner()
    except _Falsified as failure:
        raise ConformanceError(subject.label, (check,), failure.message, failure.case) from failure.__cause__
    except Flaky as exc:
        raise ConformanceError(
            subject.label, (check,), f"fails, but not reproducibly (hidden state or randomness?): {exc}"
        ) from exc


def _fail(message: str) -> None:
    raise _Violation(message)


def _text(value: Any) -> str:
    if isinstance(value, np.ndarray):
        return repr(value.tolist())
    if isinstance(value, float | np.floating):
        return repr(float(value))
    return repr(value)


def _describe_model(model: Any) -> str:
    fields = (
        {k: v for k, v in vars(model).items() if not k.startswith("_")} if hasattr(model, "__dict__") else {}
    )
    options = ", ".join(f"{k}={_text(v)}" for k, v in fields.items())
    return f"{getattr(model, 'name', type(model).__name__)}({options})"


def _describe(case: Any) -> str:
    if isinstance(case, _Case):
        return case.describe()
    return repr(case)


class _Case:
    """A drawn input; ``describe()`` is what a failure shows."""

    fields: dict[str, Any]

    def __init__(self, **fields: Any) -> None:
        self.fields = fields

    def __getattr__(self, name: str) -> Any:
        try:
            return self.__dict__["fields"][name]
        except KeyError:
            raise AttributeError(name) from None

    def describe(self) -> str:
        lines = []
        for key, value in self.fields.items():
            if isinstance(value, Belief):
                lines.append(f"belief.mean = {_text(value.mean)}")
                lines.append(f"belief.cov = {_text(value.cov)}")
                lines.append(f"belief.landmark_ids = {value.landmark_ids!r}")
            elif isinstance(value, PlanningProblem):
                lines.append(f"problem.controls (U) = {_text(value.controls)}")
                lines.append(f"problem.motion = {_describe_model(value.motion)}")
                lines.append(f"problem.sensor = {_describe_model(value.sensor)}")
            else:
                lines.append(f"{key} = {_text(value)}")
        return "\n".join(lines)

    def __repr__(self) -> str:
        return "case(" + "; ".join(self.describe().splitlines()) + ")"


# --------------------------------------------------------------------------------------
# The check registry


@dataclass(frozen=True)
class Check:
    """One registered property check."""

    name: str
    kind: str
    """The kind of component it checks."""
    function: Callable[..., None]
    """The public ``check_*`` function; call it with the component."""
    applies: Callable[[PlannerCapabilities], bool]
    """Whether it applies to a component with these capabilities."""
    when: str
    """When it applies, in words: ``always``, ``looks_ahead`` or ``not stochastic``."""

    @property
    def summary(self) -> str:
        """The first paragraph of the check's docstring: the property it holds, on one line."""
        first = (self.function.__doc__ or "").strip().split("\n\n")[0]
        return " ".join(first.split())


_CHECKS: dict[str, Check] = {}


def _always(capabilities: PlannerCapabilities) -> bool:
    return True


def _register(
    kind: str, applies: Callable[[PlannerCapabilities], bool] = _always, when: str = "always"
) -> Callable[[Callable[..., None]], Callable[..., None]]:
    def decorate(function: Callable[..., None]) -> Callable[..., None]:
        _CHECKS[function.__name__] = Check(function.__name__, kind, function, applies, when)
        return function

    return decorate


def registered_checks(kind: str | None = None) -> list[Check]:
    """Every check of the kit, or those of one ``kind``, in the order they run."""
    if kind is not None and kind not in KINDS:
        raise ConfigurationError(f"unknown component kind {kind!r}; known: {', '.join(KINDS)}")
    return [check for check in _CHECKS.values() if kind is None or check.kind == kind]


def checks_for(component: Any) -> list[Check]:
    """The checks that apply to ``component`` (a spec or an instance), by kind and capabilities."""
    subject = _subject(component)
    return [check for check in registered_checks(subject.kind) if check.applies(subject.capabilities)]


# --------------------------------------------------------------------------------------
# Planner checks


def _planner_cases(
    problems: st.SearchStrategy[PlanningProblem] | None,
    *,
    max_landmarks: int = 3,
    with_steps_left: bool = True,
) -> st.SearchStrategy[_Case]:
    """Beliefs of 0 to ``max_landmarks`` landmarks (ids not equal to slots), ``steps_left``
    from 1 to :data:`MAX_STEPS_LEFT`, and problems (default: of 1 to 3 controls)."""
    chosen = problems if problems is not None else strategies.planning_problems(max_controls=3)
    drawn: dict[str, st.SearchStrategy[Any]] = {
        "belief": strategies.beliefs(max_landmarks=max_landmarks, max_landmark_id=20)
    }
    if with_steps_left:
        drawn["steps_left"] = st.integers(1, MAX_STEPS_LEFT)
    drawn["problem"] = chosen
    return st.builds(_Case, **drawn)


def _plan(subject: _Subject, belief: Belief, steps_left: Any, problem: PlanningProblem) -> PlanResult:
    result = _build(subject).plan(belief, steps_left, problem)
    if not isinstance(result, PlanResult):
        _fail(f"plan() returned {type(result).__name__} {result!r}, not a PlanResult")
    return result


def _result_problems(result: PlanResult, problem: PlanningProblem, looks_ahead: bool) -> str:
    """What is wrong with a plan's shapes and bookkeeping (empty when nothing is)."""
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
    if not isinstance(indices, tuple) or len(indices) != length:
        return f"sequence_indices {indices!r} is not a tuple of {length} indices, one per planned control"
    if not all(isinstance(i, int) and not isinstance(i, bool) and 0 <= i < count for i in indices):
        return f"sequence_indices {indices!r} are not all row indices of U (0 to {count - 1})"
    if not np.array_equal(sequence, controls[list(indices)]):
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
        if looks_ahead:
            return "objective is None, but the planner declares looks_ahead=True"
    elif (
        isinstance(objective, bool)
        or not isinstance(objective, int | float)
        or not math.isfinite(float(objective))
    ):
        return f"objective must be a finite number or None, got {objective!r}"
    return ""


def _valid_result(subject: _Subject, case: _Case, steps_left: int | None = None) -> PlanResult:
    left = case.steps_left if steps_left is None else steps_left
    result = _plan(subject, case.belief, left, case.problem)
    problem = _result_problems(result, case.problem, subject.capabilities.looks_ahead)
    if problem:
        _fail(problem if steps_left is None else f"with steps_left={left}: {problem}")
    return result


@_register("planner")
def check_plan_result_shapes(
    planner: Any,
    *,
    max_examples: int | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
) -> None:
    """``plan`` returns a PlanResult of the right shapes, its sequence made of rows of ``U``.

    ``control`` is ``(control_dim,)``; ``sequence`` is ``(L, control_dim)`` with ``L ≥ 1``
    (a planner may plan past the end of the run, as a fixed-horizon MPC does), equal to
    ``U[sequence_indices]`` and starting with ``control``; ``nodes`` is a non-negative int,
    ``seconds`` a non-negative number, ``objective`` a finite number (required when the
    planner looks ahead) or ``None``.
    """
    subject = _subject(planner, "planner")
    _run(
        subject,
        "check_plan_result_shapes",
        _planner_cases(problems),
        lambda case: _valid_result(subject, case),
        max_examples,
    )


@_register("planner")
def check_control_in_u(
    planner: Any,
    *,
    max_examples: int | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
) -> None:
    """The control to apply is exactly a row of ``U``."""
    subject = _subject(planner, "planner")

    def prop(case: _Case) -> None:
        result = _plan(subject, case.belief, case.steps_left, case.problem)
        control = np.asarray(result.control)
        if not any(np.array_equal(control, row) for row in case.problem.controls):
            _fail(f"the control {control.tolist()} is not a row of U")

    _run(subject, "check_control_in_u", _planner_cases(problems), prop, max_examples)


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
    problems: st.SearchStrategy[PlanningProblem] | None = None,
) -> None:
    """``plan`` leaves the belief, the problem's ``U`` and its models as they were."""
    subject = _subject(planner, "planner")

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

    _run(subject, "check_inputs_not_mutated", _planner_cases(problems), prop, max_examples)


def _not_stochastic(capabilities: PlannerCapabilities) -> bool:
    return not capabilities.stochastic


@_register("planner", applies=_not_stochastic, when="not stochastic")
def check_same_input_same_plan(
    planner: Any,
    *,
    max_examples: int | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
) -> None:
    """Two fresh copies of a non-stochastic planner give the same plan for the same input."""
    subject = _subject(planner, "planner")

    def prop(case: _Case) -> None:
        first = _plan(subject, case.belief, case.steps_left, case.problem)
        second = _plan(subject, case.belief, case.steps_left, case.problem)
        if first.sequence_indices != second.sequence_indices:
            _fail(f"planned {first.sequence_indices}, then {second.sequence_indices}")
        a, b = first.objective, second.objective
        if (a is None) != (b is None) or (
            a is not None and b is not None and not math.isclose(a, b, rel_tol=BATCH_TOLERANCE)
        ):
            _fail(f"predicted objective {a!r}, then {b!r}")

    _run(subject, "check_same_input_same_plan", _planner_cases(problems), prop, max_examples)


def _objective_of(planner: Any) -> Objective:
    """The objective a look-ahead planner minimises: its ``objective`` attribute, else trace."""
    objective = getattr(planner, "objective", None)
    if objective is None:
        return default_registry().create("objective", DEFAULT_OBJECTIVE)
    if isinstance(objective, str):
        return default_registry().create("objective", objective)
    if callable(objective):
        return objective
    raise ConfigurationError(
        f"planner {getattr(planner, 'name', planner)!r}: objective must be an objective or its "
        f"registered name, got {objective!r}"
    )


def _looks_ahead(capabilities: PlannerCapabilities) -> bool:
    return capabilities.looks_ahead


@_register("planner", applies=_looks_ahead, when="looks_ahead")
def check_objective_matches_rollout(
    planner: Any,
    *,
    max_examples: int | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
) -> None:
    """The predicted objective equals the engine's rollout of the returned sequence.

    The objective is the planner's ``objective`` attribute (an objective, or a registered
    name), ``trace`` when it has none; the rollout is
    :meth:`~activeslam.lookahead.LookaheadEngine.evaluate`.
    """
    subject = _subject(planner, "planner")

    def prop(case: _Case) -> None:
        instance = _build(subject)
        result = instance.plan(case.belief, case.steps_left, case.problem)
        if not isinstance(result, PlanResult) or result.objective is None:
            _fail(f"plan() returned no predicted objective: {result!r}")
        engine = LookaheadEngine(case.problem, _objective_of(instance))
        rolled = engine.evaluate(case.belief, list(result.sequence_indices))
        if not math.isclose(result.objective, rolled, rel_tol=ROLLOUT_TOLERANCE, abs_tol=ROLLOUT_TOLERANCE):
            _fail(
                f"predicted objective {result.objective!r} for {result.sequence_indices}, "
                f"but the engine's rollout gives {rolled!r}"
            )

    _run(subject, "check_objective_matches_rollout", _planner_cases(problems), prop, max_examples)


@_register("planner")
def check_zero_landmarks(
    planner: Any,
    *,
    max_examples: int | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
) -> None:
    """A belief with no landmark in the state (the robot alone) gets a valid plan."""
    subject = _subject(planner, "planner")
    _run(
        subject,
        "check_zero_landmarks",
        _planner_cases(problems, max_landmarks=0),
        lambda case: _valid_result(subject, case),
        max_examples,
    )


@_register("planner")
def check_single_control(
    planner: Any,
    *,
    max_examples: int | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
) -> None:
    """With one control in ``U`` the plan is that control, at every step of the sequence."""
    subject = _subject(planner, "planner")

    def prop(case: _Case) -> None:
        problem = case.problem
        alone = PlanningProblem(problem.motion, problem.sensor, problem.controls[:1])
        result = _plan(subject, case.belief, case.steps_left, alone)
        wrong = _result_problems(result, alone, subject.capabilities.looks_ahead)
        if wrong:
            _fail(wrong)
        if set(result.sequence_indices) != {0}:
            _fail(f"U has one control, but sequence_indices are {result.sequence_indices}")

    _run(subject, "check_single_control", _planner_cases(problems), prop, max_examples)


@_register("planner")
def check_every_horizon(
    planner: Any,
    *,
    max_examples: int | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
) -> None:
    """Every ``steps_left`` from 1 to 4 (:data:`MAX_STEPS_LEFT`), on one belief, gets a valid plan."""
    subject = _subject(planner, "planner")

    def prop(case: _Case) -> None:
        for steps_left in range(1, MAX_STEPS_LEFT + 1):
            try:
                _valid_result(subject, case, steps_left)
            except _Violation:
                raise
            except Exception as exc:
                _fail(f"with steps_left={steps_left}: raised {type(exc).__name__}: {exc}")

    cases = _planner_cases(problems, with_steps_left=False)
    _run(subject, "check_every_horizon", cases, prop, max_examples)


@_register("planner")
def check_invalid_input_raises(
    planner: Any,
    *,
    max_examples: int | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
) -> None:
    """A ``steps_left`` that is not a positive integer raises ValueError or TypeError naming it.

    Tried: :data:`INVALID_STEPS_LEFT` (0, −1, 1.5 and ``"2"``).
    """
    subject = _subject(planner, "planner")

    def prop(case: _Case) -> None:
        for bad in INVALID_STEPS_LEFT:
            instance = _build(subject)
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
                planned = getattr(result, "sequence_indices", result)
                _fail(f"steps_left={bad!r} was accepted (planned {planned!r}) instead of raising an error")

    cases = _planner_cases(problems, with_steps_left=False)
    _run(subject, "check_invalid_input_raises", cases, prop, max_examples)


# --------------------------------------------------------------------------------------
# Model checks


def _close(actual: Any, expected: Any, tolerance: float) -> bool:
    a = np.asarray(actual, dtype=float)
    b = np.asarray(expected, dtype=float)
    return a.shape == b.shape and bool(np.allclose(a, b, rtol=tolerance, atol=tolerance))


def _require_shape(what: str, value: Any, shape: tuple[int, ...]) -> Array:
    array = np.asarray(value)
    if array.shape != shape:
        _fail(f"{what} has shape {array.shape}, expected {shape}")
    return array


def _covariance_problem(cov: Any, dim: int, what: str) -> str:
    matrix = np.asarray(cov, dtype=float)
    if matrix.shape != (dim, dim):
        return f"{what} has shape {matrix.shape}, expected ({dim}, {dim})"
    if not np.all(np.isfinite(matrix)):
        return f"{what} is not finite"
    if not is_symmetric(matrix):
        return f"{what} is not symmetric"
    if not is_psd(matrix):
        return f"{what} is not positive semi-definite: eigenvalues {np.linalg.eigvalsh(matrix).tolist()}"
    return ""


def _static_check(subject: _Subject, check: str, model: Any, attribute: str, dim: int) -> None:
    try:
        value = getattr(model, attribute)
    except Exception as exc:
        raise ConformanceError(
            subject.label, (check,), f"{attribute} raised {type(exc).__name__}: {exc}"
        ) from exc
    problem = _covariance_problem(value, dim, attribute)
    if problem:
        raise ConformanceError(subject.label, (check,), problem, f"{attribute} = {_text(np.asarray(value))}")


def _controls_for(model: Any, controls: st.SearchStrategy[Array] | None) -> st.SearchStrategy[Array]:
    if controls is not None:
        return controls
    return hnp.arrays(float, (int(model.control_dim),), elements=st.floats(-2.0, 2.0))


def _noise_for(model: Any) -> st.SearchStrategy[Array]:
    return hnp.arrays(float, (int(model.noise_dim),), elements=st.floats(-0.3, 0.3))


@_register("motion_model")
def check_motion_noise_cov_symmetric_psd(
    motion_model: Any, *, max_examples: int | None = None, controls: st.SearchStrategy[Array] | None = None
) -> None:
    """``noise_cov`` Σ is a finite, symmetric, positive semi-definite ``noise_dim`` square matrix."""
    subject = _subject(motion_model, "motion_model")
    model = _build(subject)
    _static_check(subject, "check_motion_noise_cov_symmetric_psd", model, "noise_cov", int(model.noise_dim))


@_register("motion_model")
def check_motion_step_conventions(
    motion_model: Any, *, max_examples: int | None = None, controls: st.SearchStrategy[Array] | None = None
) -> None:
    """``step`` returns a finite ``[x, y, φ]`` with φ in (−π, π]; ``noise=None`` means zero noise."""
    subject = _subject(motion_model, "motion_model")
    model = _build(subject)

    def prop(case: _Case) -> None:
        moved = _require_shape("step(pose, control)", model.step(case.pose, case.control), (ROBOT_DIM,))
        if not np.all(np.isfinite(moved)):
            _fail(f"step(pose, control) = {moved.tolist()} is not finite")
        if not -math.pi < moved[2] <= math.pi:
            _fail(f"the heading {moved[2]!r} of step(pose, control) is not wrapped to (−π, π]")
        quiet = model.step(case.pose, case.control, np.zeros(int(model.noise_dim)))
        if not _close(quiet, moved, BATCH_TOLERANCE):
            _fail(
                f"step with noise=None gives {moved.tolist()}, with zero noise {np.asarray(quiet).tolist()}"
            )
        noisy = _require_shape(
            "step(pose, control, noise)", model.step(case.pose, case.control, case.noise), (ROBOT_DIM,)
        )
        if not -math.pi < noisy[2] <= math.pi:
            _fail(f"the heading {noisy[2]!r} of step(pose, control, noise) is not wrapped to (−π, π]")

    cases = st.builds(
        _Case, pose=strategies.poses(), control=_controls_for(model, controls), noise=_noise_for(model)
    )
    _run(subject, "check_motion_step_conventions", cases, prop, max_examples)


@_register("motion_model")
def check_motion_jacobians_match_finite_differences(
    motion_model: Any, *, max_examples: int | None = None, controls: st.SearchStrategy[Array] | None = None
) -> None:
    """``jacobians`` F1 = ∂f/∂pose and F2 = ∂f/∂noise (at zero noise) equal central differences."""
    subject = _subject(motion_model, "motion_model")
    model = _build(subject)
    noise_dim = int(model.noise_dim)

    def prop(case: _Case) -> None:
        pose, control = case.pose, case.control
        f1, f2 = model.jacobians(pose, control)
        _require_shape("F1", f1, (ROBOT_DIM, ROBOT_DIM))
        _require_shape("F2", f2, (ROBOT_DIM, noise_dim))
        numeric_f1 = numerical_jacobian(
            lambda p: model.step(p, control), pose, difference=wrapped_heading_difference
        )
        numeric_f2 = numerical_jacobian(
            lambda d: model.step(pose, control, d), np.zeros(noise_dim), difference=wrapped_heading_difference
        )
        if not _close(f1, numeric_f1, JACOBIAN_TOLERANCE):
            _fail(f"F1 = {_text(np.asarray(f1))}, central differences give {_text(numeric_f1)}")
        if not _close(f2, numeric_f2, JACOBIAN_TOLERANCE):
            _fail(f"F2 = {_text(np.asarray(f2))}, central differences give {_text(numeric_f2)}")

    cases = st.builds(_Case, pose=strategies.poses(), control=_controls_for(model, controls))
    _run(subject, "check_motion_jacobians_match_finite_differences", cases, prop, max_examples)


def _batch_shape() -> st.SearchStrategy[tuple[int, int]]:
    return st.tuples(st.integers(1, 2), st.integers(1, 3))


@_register("motion_model")
def check_motion_batch_matches_single(
    motion_model: Any, *, max_examples: int | None = None, controls: st.SearchStrategy[Array] | None = None
) -> None:
    """``step`` and ``jacobians`` on a ``(b1, b2)`` batch equal the calls one pose at a time."""
    subject = _subject(motion_model, "motion_model")
    model = _build(subject)
    noise_dim, control_dim = int(model.noise_dim), int(model.control_dim)

    pose_strategy, control_strategy = strategies.poses(), _controls_for(model, controls)
    noise_strategy = _noise_for(model)

    @st.composite
    def cases(draw: st.DrawFn) -> _Case:
        shape = draw(_batch_shape())
        count = shape[0] * shape[1]
        pose_list = [draw(pose_strategy) for _ in range(count)]
        control_list = [draw(control_strategy) for _ in range(count)]
        noise_list = [draw(noise_strategy) for _ in range(count)]
        return _Case(
            poses=np.array(pose_list).reshape(*shape, ROBOT_DIM),
            controls=np.array(control_list).reshape(*shape, control_dim),
            noise=np.array(noise_list).reshape(*shape, noise_dim),
        )

    def prop(case: _Case) -> None:
        shape = case.poses.shape[:-1]
        moved = _require_shape(
            "batched step", model.step(case.poses, case.controls, case.noise), (*shape, ROBOT_DIM)
        )
        f1, f2 = model.jacobians(case.poses, case.controls)
        _require_shape("batched F1", f1, (*shape, ROBOT_DIM, ROBOT_DIM))
        _require_shape("batched F2", f2, (*shape, ROBOT_DIM, noise_dim))
        for index in np.ndindex(*shape):
            pose, control, noise = case.poses[index], case.controls[index], case.noise[index]
            single = model.step(pose, control, noise)
            if not _close(moved[index], single, BATCH_TOLERANCE):
                _fail(
                    f"step of batch element {index} is {moved[index].tolist()}, "
                    f"alone {np.asarray(single).tolist()}"
                )
            one_f1, one_f2 = model.jacobians(pose, control)
            if not _close(np.asarray(f1)[index], one_f1, BATCH_TOLERANCE):
                _fail(f"F1 of batch element {index} differs from the single call")
            if not _close(np.asarray(f2)[index], one_f2, BATCH_TOLERANCE):
                _fail(f"F2 of batch element {index} differs from the single call")

    _run(subject, "check_motion_batch_matches_single", cases(), prop, max_examples)


def _sensor_cases() -> st.SearchStrategy[_Case]:
    """A pose and 1 to 5 landmarks 1 m to 15 m from it."""
    pose_strategy, layouts = strategies.poses(), strategies.landmark_layouts(min_landmarks=1)

    @st.composite
    def cases(draw: st.DrawFn) -> _Case:
        pose = draw(pose_strategy)
        return _Case(pose=pose, landmarks=pose[:2] + draw(layouts))

    return cases()


@_register("sensor_model")
def check_sensor_noise_cov_symmetric_psd(sensor_model: Any, *, max_examples: int | None = None) -> None:
    """``noise_cov`` R is a finite, symmetric, positive semi-definite ``obs_dim`` square matrix."""
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)
    _static_check(subject, "check_sensor_noise_cov_symmetric_psd", model, "noise_cov", int(model.obs_dim))


def _per_landmark_jacobian(
    function: Callable[[Array], Array], at: Array, difference: Callable[[Array, Array], Any] | None
) -> Array:
    """``∂ out[i] / ∂ at[i]`` of a per-landmark map ``(m, d) → (m, k)``: shape ``(m, k, d)``."""
    full = numerical_jacobian(function, at, difference=difference)  # (m, k, m, d)
    return np.stack([full[i, :, i, :] for i in range(at.shape[0])]).reshape(at.shape[0], -1, at.shape[1])


@_register("sensor_model")
def check_sensor_jacobians_match_finite_differences(
    sensor_model: Any, *, max_examples: int | None = None
) -> None:
    """``jacobians`` H_robot and H_landmark equal central differences of ``observe`` (via ``residual``)."""
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)
    k = int(model.obs_dim)

    def prop(case: _Case) -> None:
        pose, landmarks = case.pose, case.landmarks
        m = landmarks.shape[0]
        h_robot, h_landmark = model.jacobians(pose, landmarks)
        _require_shape("H_robot", h_robot, (m, k, ROBOT_DIM))
        _require_shape("H_landmark", h_landmark, (m, k, LANDMARK_DIM))
        numeric_robot = numerical_jacobian(
            lambda p: model.observe(p, landmarks), pose, difference=model.residual
        )
        numeric_landmark = _per_landmark_jacobian(
            lambda points: model.observe(pose, points), landmarks, model.residual
        )
        if not _close(h_robot, numeric_robot, JACOBIAN_TOLERANCE):
            _fail(f"H_robot = {_text(np.asarray(h_robot))}, central differences give {_text(numeric_robot)}")
        if not _close(h_landmark, numeric_landmark, JACOBIAN_TOLERANCE):
            _fail(
                f"H_landmark = {_text(np.asarray(h_landmark))}, "
                f"central differences give {_text(numeric_landmark)}"
            )

    _run(subject, "check_sensor_jacobians_match_finite_differences", _sensor_cases(), prop, max_examples)


@_register("sensor_model")
def check_inverse_jacobians_match_finite_differences(
    sensor_model: Any, *, max_examples: int | None = None
) -> None:
    """``inverse_jacobians`` G_robot and G_z equal central differences of ``inverse``."""
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)
    k = int(model.obs_dim)

    def prop(case: _Case) -> None:
        pose = case.pose
        z = np.asarray(model.observe(pose, case.landmarks), dtype=float)
        m = z.shape[0]
        g_robot, g_z = model.inverse_jacobians(pose, z)
        _require_shape("G_robot", g_robot, (m, LANDMARK_DIM, ROBOT_DIM))
        _require_shape("G_z", g_z, (m, LANDMARK_DIM, k))
        numeric_robot = numerical_jacobian(lambda p: model.inverse(p, z), pose)
        numeric_z = _per_landmark_jacobian(lambda zz: model.inverse(pose, zz), z, None)
        if not _close(g_robot, numeric_robot, JACOBIAN_TOLERANCE):
            _fail(f"G_robot = {_text(np.asarray(g_robot))}, central differences give {_text(numeric_robot)}")
        if not _close(g_z, numeric_z, JACOBIAN_TOLERANCE):
            _fail(f"G_z = {_text(np.asarray(g_z))}, central differences give {_text(numeric_z)}")

    _run(subject, "check_inverse_jacobians_match_finite_differences", _sensor_cases(), prop, max_examples)


@_register("sensor_model")
def check_sensor_batch_matches_single(sensor_model: Any, *, max_examples: int | None = None) -> None:
    """``observe``, ``jacobians``, ``visible``, ``inverse`` and ``inverse_jacobians`` on a batch
    of poses equal the calls one pose at a time."""
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)
    k = int(model.obs_dim)

    pose_strategy, offsets = strategies.poses(), strategies.poses(extent=0.28)
    layouts = strategies.landmark_layouts(min_landmarks=1, min_distance=1.0)

    @st.composite
    def cases(draw: st.DrawFn) -> _Case:
        first = draw(pose_strategy)
        landmarks = first[:2] + draw(layouts)
        shape = draw(_batch_shape())
        # The other poses of the batch lie within 0.4 m of the first (any heading), so at
        # least 0.6 m from every landmark.
        poses = [first]
        for _ in range(shape[0] * shape[1] - 1):
            offset = draw(offsets)
            poses.append(np.array([first[0] + offset[0], first[1] + offset[1], offset[2]]))
        return _Case(poses=np.array(poses).reshape(*shape, ROBOT_DIM), landmarks=landmarks)

    def prop(case: _Case) -> None:
        poses, landmarks = case.poses, case.landmarks
        shape, m = poses.shape[:-1], landmarks.shape[0]
        z = _require_shape("batched observe", model.observe(poses, landmarks), (*shape, m, k))
        h_robot, h_landmark = model.jacobians(poses, landmarks)
        _require_shape("batched H_robot", h_robot, (*shape, m, k, ROBOT_DIM))
        _require_shape("batched H_landmark", h_landmark, (*shape, m, k, LANDMARK_DIM))
        seen = _require_shape("batched visible", model.visible(poses, landmarks), (*shape, m))
        if seen.dtype != np.bool_:
            _fail(f"visible returned dtype {seen.dtype}, expected bool")
        back = _require_shape("batched inverse", model.inverse(poses, z), (*shape, m, LANDMARK_DIM))
        g_robot, g_z = model.inverse_jacobians(poses, z)
        _require_shape("batched G_robot", g_robot, (*shape, m, LANDMARK_DIM, ROBOT_DIM))
        _require_shape("batched G_z", g_z, (*shape, m, LANDMARK_DIM, k))
        for index in np.ndindex(*shape):
            pose = poses[index]
            pairs = [
                ("observe", z[index], model.observe(pose, landmarks)),
                ("H_robot", np.asarray(h_robot)[index], model.jacobians(pose, landmarks)[0]),
                ("H_landmark", np.asarray(h_landmark)[index], model.jacobians(pose, landmarks)[1]),
                ("inverse", back[index], model.inverse(pose, z[index])),
                ("G_robot", np.asarray(g_robot)[index], model.inverse_jacobians(pose, z[index])[0]),
                ("G_z", np.asarray(g_z)[index], model.inverse_jacobians(pose, z[index])[1]),
            ]
            for what, batched, single in pairs:
                if not _close(batched, single, BATCH_TOLERANCE):
                    _fail(
                        f"{what} of batch element {index} is {_text(np.asarray(batched))}, "
                        f"alone {_text(np.asarray(single))}"
                    )
            alone = np.asarray(model.visible(pose, landmarks))
            if not np.array_equal(seen[index], alone):
                _fail(f"visible of batch element {index} is {seen[index].tolist()}, alone {alone.tolist()}")

    _run(subject, "check_sensor_batch_matches_single", cases(), prop, max_examples)


def _round_trip_error(model: Any, pose: Array, landmarks: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
    z = model.observe(pose, landmarks)
    recovered = np.asarray(model.inverse(pose, z), dtype=float)
    _require_shape("inverse(pose, observe(pose, landmarks))", recovered, landmarks.shape)
    scale = np.maximum(1.0, np.linalg.norm(landmarks, axis=-1))
    error = np.linalg.norm(recovered - landmarks, axis=-1) / scale
    seen = _require_shape("visible(pose, landmarks)", model.visible(pose, landmarks), landmarks.shape[:1])
    return recovered, error, np.asarray(seen, dtype=bool)


@_register("sensor_model")
def check_inverse_observation_round_trip(sensor_model: Any, *, max_examples: int | None = None) -> None:
    """``inverse(pose, observe(pose, L))`` gives back every visible landmark L."""
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)

    def prop(case: _Case) -> None:
        recovered, error, seen = _round_trip_error(model, case.pose, case.landmarks)
        for i in np.flatnonzero(seen & (error > ROUND_TRIP_TOLERANCE)):
            _fail(
                f"visible landmark {case.landmarks[i].tolist()} comes back from its observation as "
                f"{recovered[i].tolist()}"
            )

    _run(subject, "check_inverse_observation_round_trip", _sensor_cases(), prop, max_examples)


@_register("sensor_model")
def check_visibility_consistent_with_inverse(sensor_model: Any, *, max_examples: int | None = None) -> None:
    """``visible`` agrees on a landmark and on the inverse of its observation.

    A landmark the sensor does not see must not come back from its observation as one it
    does (as a saturating range would make it), and the reverse. Landmarks that come back
    where they were are equal up to round-off, and are not compared.
    """
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)

    def prop(case: _Case) -> None:
        pose, landmarks = case.pose, case.landmarks
        recovered, error, seen = _round_trip_error(model, pose, landmarks)
        again = _require_shape("visible(pose, recovered)", model.visible(pose, recovered), seen.shape)
        for i in np.flatnonzero((seen != again.astype(bool)) & (error > ROUND_TRIP_TOLERANCE)):
            state = "visible" if seen[i] else "not visible"
            _fail(
                f"landmark {landmarks[i].tolist()} is {state}, but the inverse of its observation, "
                f"{recovered[i].tolist()}, is {'not ' if again[i] == 0 else ''}visible"
            )

    _run(subject, "check_visibility_consistent_with_inverse", _sensor_cases(), prop, max_examples)


# --------------------------------------------------------------------------------------
# Objective checks


_STATE_SIZES = tuple(ROBOT_DIM + LANDMARK_DIM * m for m in range(4))
"""Sizes of the covariances the objective checks draw: the robot and 0 to 3 landmarks."""

_COVARIANCES = {n: strategies.spd_matrices(n) for n in _STATE_SIZES}
_GAPS = {n: strategies.spd_matrices(n, min_eigenvalue=1e-4, max_eigenvalue=1.0) for n in _STATE_SIZES}


@st.composite
def _cov_batches(draw: st.DrawFn, leading: int) -> Array:
    n = draw(st.sampled_from(_STATE_SIZES))
    shape = draw(st.tuples(*[st.integers(1, 3) for _ in range(leading)]))
    covs = [draw(_COVARIANCES[n]) for _ in range(int(np.prod(shape)))]
    return np.array(covs).reshape(*shape, n, n)


def _costs(objective: Any, covs: Array) -> Array:
    return np.asarray(objective(covs.copy()), dtype=float)


@_register("objective")
def check_objective_shapes(objective: Any, *, max_examples: int | None = None) -> None:
    """Costs of a ``(b, n, n)`` batch of covariances have shape ``(b,)`` and are finite."""
    subject = _subject(objective, "objective")
    function = _build(subject)

    def prop(case: _Case) -> None:
        costs = _require_shape("the costs", _costs(function, case.covs), case.covs.shape[:1])
        if not np.all(np.isfinite(costs)):
            _fail(f"costs {costs.tolist()} of positive-definite covariances are not all finite")

    _run(subject, "check_objective_shapes", st.builds(_Case, covs=_cov_batches(1)), prop, max_examples)


@_register("objective")
def check_objective_batch_matches_single(objective: Any, *, max_examples: int | None = None) -> None:
    """Costs of a ``(b1, b2, n, n)`` batch equal the costs of each covariance alone."""
    subject = _subject(objective, "objective")
    function = _build(subject)

    def prop(case: _Case) -> None:
        covs = case.covs
        costs = _require_shape("the costs", _costs(function, covs), covs.shape[:2])
        for index in np.ndindex(*covs.shape[:2]):
            alone = _require_shape("the cost of a batch of one", _costs(function, covs[index][None]), (1,))
            if not _close(costs[index], alone[0], BATCH_TOLERANCE):
                _fail(f"cost of batch element {index} is {float(costs[index])!r}, alone {float(alone[0])!r}")

    _run(
        subject,
        "check_objective_batch_matches_single",
        st.builds(_Case, covs=_cov_batches(2)),
        prop,
        max_examples,
    )


@st.composite
def _loewner_pairs(draw: st.DrawFn) -> _Case:
    n = draw(st.sampled_from(_STATE_SIZES))
    smaller = draw(_COVARIANCES[n])
    if draw(st.booleans()):
        direction = draw(hnp.arrays(float, n, elements=st.floats(-1.0, 1.0)))
        gap = draw(st.floats(1e-3, 10.0)) * np.outer(direction, direction)
    else:
        gap = draw(_GAPS[n])
    larger = smaller + gap
    return _Case(smaller=smaller, larger=0.5 * (larger + larger.T))


@_register("objective")
def check_objective_loewner_monotone(objective: Any, *, max_examples: int | None = None) -> None:
    """Monotone under the Loewner order: if ``A ⪯ B`` then ``f(A) ≤ f(B)``."""
    subject = _subject(objective, "objective")
    function = _build(subject)

    def prop(case: _Case) -> None:
        costs = _costs(function, np.stack([case.smaller, case.larger]))
        low, high = float(costs[0]), float(costs[1])
        slack = MONOTONE_TOLERANCE * max(1.0, abs(low), abs(high))
        if not low <= high + slack:
            _fail(f"f(A) = {low!r} > f(B) = {high!r} although A ⪯ B (B − A is positive semi-definite)")

    _run(subject, "check_objective_loewner_monotone", _loewner_pairs(), prop, max_examples)


# --------------------------------------------------------------------------------------
# Running every check that applies


def _expected(
    subject: _Subject, expected_failed_checks: Mapping[str, str] | None, applicable: Iterable[Check]
) -> dict[str, str]:
    if expected_failed_checks is None:
        return {}
    if not isinstance(expected_failed_checks, Mapping):
        raise ConfigurationError(
            f"expected_failed_checks must map check names to reasons, got {expected_failed_checks!r}"
        )
    names = [check.name for check in applicable]
    unknown = sorted(set(expected_failed_checks) - set(names))
    if unknown:
        raise ConfigurationError(
            f"expected_failed_checks names {unknown}, which are not checks of {subject.label}; "
            f"its checks are: {', '.join(names)}"
        )
    for name, reason in expected_failed_checks.items():
        if not isinstance(reason, str) or not reason.strip():
            raise ConfigurationError(f"expected_failed_checks[{name!r}] must give the reason, got {reason!r}")
    return dict(expected_failed_checks)


def _run_all(
    component: Any,
    kind: str,
    expected_failed_checks: Mapping[str, str] | None,
    options: dict[str, Any],
) -> list[CheckOutcome]:
    subject = _subject(component, kind)
    applicable = checks_for(subject)
    expected = _expected(subject, expected_failed_checks, applicable)
    _build(subject)  # a component that cannot be built fails once, not once per check
    outcomes: list[CheckOutcome] = []
    failures: list[ConformanceError] = []
    surprises: list[str] = []
    for check in applicable:
        try:
            check.function(subject, **options)
        except ConformanceError as error:
            if check.name in expected:
                outcomes.append(CheckOutcome(check.name, "expected failure", str(error)))
            else:
                failures.append(error)
        else:
            if check.name in expected:
                surprises.append(check.name)
            else:
                outcomes.append(CheckOutcome(check.name, "passed"))
    if failures or surprises:
        parts = [str(error) for error in failures]
        parts += [
            f"{name} passed, but expected_failed_checks says it fails ({expected[name]}); remove it"
            for name in surprises
        ]
        names = tuple(error.checks[0] for error in failures) + tuple(surprises)
        raise ConformanceError(subject.label, names, f"{len(names)} check(s) failed\n\n" + "\n\n".join(parts))
    return outcomes


def check_planner(
    planner: Any,
    *,
    expected_failed_checks: Mapping[str, str] | None = None,
    max_examples: int | None = None,
    problems: st.SearchStrategy[PlanningProblem] | None = None,
) -> list[CheckOutcome]:
    """Run every planner check that applies to ``planner`` (a :class:`PlannerSpec` or instance).

    The capabilities come from the spec; for an instance, from its ``capabilities``
    attribute, else from the registered spec whose factory is its class, else the defaults
    (no look-ahead, not stochastic). A spec is built with no options; to check other
    options, pass an instance (each case plans on a fresh deep copy of it).

    :param expected_failed_checks: ``{check name: reason}`` of known failures; they are
        reported, not raised, and one that passes is an error.
    :param max_examples: hypothesis examples per check (default: the active profile's).
    :param problems: a strategy of planning problems (default
        :func:`~activeslam.testing.strategies.planning_problems`), for planners of other
        models.
    :returns: the outcome of every check that ran.
    :raises ConformanceError: listing every unexpected failure.
    """
    return _run_all(
        planner, "planner", expected_failed_checks, {"max_examples": max_examples, "problems": problems}
    )


def check_motion_model(
    motion_model: Any,
    *,
    expected_failed_checks: Mapping[str, str] | None = None,
    max_examples: int | None = None,
    controls: st.SearchStrategy[Array] | None = None,
) -> list[CheckOutcome]:
    """Run every motion-model check on ``motion_model`` (a :class:`MotionModelSpec` or instance).

    :param controls: a strategy of single controls ``(control_dim,)`` (default: each
        component uniform in ±2).
    :returns: the outcome of every check; :class:`ConformanceError` lists the failures.
    """
    return _run_all(
        motion_model,
        "motion_model",
        expected_failed_checks,
        {"max_examples": max_examples, "controls": controls},
    )


def check_sensor_model(
    sensor_model: Any,
    *,
    expected_failed_checks: Mapping[str, str] | None = None,
    max_examples: int | None = None,
) -> list[CheckOutcome]:
    """Run every sensor-model check on ``sensor_model`` (a :class:`SensorModelSpec` or instance).

    :returns: the outcome of every check; :class:`ConformanceError` lists the failures.
    """
    return _run_all(sensor_model, "sensor_model", expected_failed_checks, {"max_examples": max_examples})


def check_objective(
    objective: Any,
    *,
    expected_failed_checks: Mapping[str, str] | None = None,
    max_examples: int | None = None,
) -> list[CheckOutcome]:
    """Run every objective check on ``objective`` (an :class:`ObjectiveSpec` or instance).

    :returns: the outcome of every check; :class:`ConformanceError` lists the failures.
    """
    return _run_all(objective, "objective", expected_failed_checks, {"max_examples": max_examples})


def _component_id(subject: _Subject) -> str:
    return f"{subject.kind}-{subject.name}"


def parametrize_with_checks(
    components: Iterable[Any],
    *,
    expected_failed_checks: Mapping[str, str] | Callable[[Any], Mapping[str, str] | None] | None = None,
    max_examples: int | None = None,
) -> Any:
    """A ``pytest.mark.parametrize`` over (component, check) with ids ``kind-name-check``.

    Use it as ``@parametrize_with_checks([...])`` on ``def test_x(component, check):
    check(component)``. A second component of the same kind and name gets ``#2`` after its
    name, and so on. A known failure is marked ``xfail(strict=True)`` with its reason, so it
    fails the run once it is fixed.

    :param components: specs or instances of any kind, e.g. every spec of a registry.
    :param expected_failed_checks: ``{check name: reason}`` for every component, or a
        function of the component returning that mapping (or ``None``).
    :param max_examples: hypothesis examples per check (default: the active profile's).
    :returns: the pytest mark.
    """
    import pytest

    params = []
    seen: dict[str, int] = {}
    for component in components:
        subject = _subject(component)
        base = _component_id(subject)
        seen[base] = seen.get(base, 0) + 1
        label = base if seen[base] == 1 else f"{base}#{seen[base]}"
        applicable = checks_for(subject)
        wanted = (
            expected_failed_checks(component) if callable(expected_failed_checks) else expected_failed_checks
        )
        expected = _expected(subject, wanted, applicable)
        for check in applicable:
            function = (
                check.function
                if max_examples is None
                else functools.partial(check.function, max_examples=max_examples)
            )
            marks = (
                [pytest.mark.xfail(reason=expected[check.name], raises=ConformanceError, strict=True)]
                if check.name in expected
                else []
            )
            params.append(pytest.param(component, function, marks=marks, id=f"{label}-{check.name}"))
    return pytest.mark.parametrize(("component", "check"), params)
