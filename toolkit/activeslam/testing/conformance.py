"""The conformance kit: property checks every planner, model and objective must pass.

Modelled on scikit-learn's ``check_estimator``. Each property is a public ``check_*``
function taking a component (its spec, or a built instance) that returns ``None`` or raises
:class:`ConformanceError` naming the component, the property and a counter-example: the
first edge case that breaks it, else the smallest drawn case hypothesis found. The checks
that apply to a component are chosen from its kind and declared capabilities:

- :func:`check_planner`, :func:`check_motion_model`, :func:`check_sensor_model` and
  :func:`check_objective` run every check that applies and report them together;
- :func:`parametrize_with_checks` makes one pytest test per (component, check);
- known failures are data: ``expected_failed_checks={check_name: reason}``.

Every check first runs fixed edge cases (headings at ±π with turns that cross it, zero and
negative speeds, the robot alone, one step left and the longest horizon, batches of unequal
shapes), then cases drawn with hypothesis under the active settings profile (the
derandomised ``ci`` profile when ``CI`` is set), with ``deadline=None``. ``max_examples``
overrides the profile's example count and ``seed`` fixes the draw. The kit keeps no example
database (it writes nothing into the working directory) unless given one as ``database``.
Names (the default problems' models, a planner's objective and capabilities) are looked
up in ``registry``, the default registry unless given.
"""

from __future__ import annotations

import copy
import dataclasses
import functools
import math
import tempfile
from collections.abc import Callable, Iterable, Iterator, Mapping
from contextlib import contextmanager
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np
from hypothesis import HealthCheck, Phase, example, given, settings
from hypothesis import seed as fixed_seed
from hypothesis import strategies as st
from hypothesis.configuration import set_hypothesis_home_dir, storage_directory
from hypothesis.database import ExampleDatabase
from hypothesis.errors import Flaky, HypothesisException
from hypothesis.extra import numpy as hnp
from numpy.typing import NDArray

from ..belief import Belief
from ..errors import ConfigurationError
from ..lookahead import LookaheadEngine
from ..models import LANDMARK_DIM, ROBOT_DIM, Array, MotionModel, SensorModel
from ..options import integer
from ..planning import DiagonalObjective, Objective, PlanningProblem, PlanResult, StochasticPlanner, start_run
from ..registry import Registry, default_registry
from ..specs import ComponentSpec, PlannerCapabilities, PlannerSpec
from . import strategies
from .numerics import (
    BATCH_TOLERANCE,
    DIAGONAL_WEIGHTS_TOLERANCE,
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
    "Subject",
    "check_control_in_box",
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
    "check_objective_diagonal_weights",
    "check_objective_loewner_monotone",
    "check_objective_matches_rollout",
    "check_objective_shapes",
    "check_one_instance_two_problems",
    "check_plan_result_shapes",
    "check_planner",
    "check_same_input_same_plan",
    "check_same_stream_same_plan",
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
        """The input that breaks it, as text (or ``None``): the first edge case that does, else
        the smallest drawn case hypothesis found."""
        text = f"{component} fails {', '.join(checks)}: {message}"
        if counterexample:
            text += "\ncounter-example:\n" + _indent(counterexample)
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
class Subject:
    """A component as the kit checks it: what :attr:`Check.applies` is asked about."""

    kind: str
    """``planner``, ``motion_model``, ``sensor_model`` or ``objective``."""
    name: str
    """Its registered name (or its own ``name``)."""
    make: Callable[[], Any]
    """Builds a fresh instance for each check."""
    capabilities: PlannerCapabilities
    """What the planner declares (the defaults for other kinds)."""

    @property
    def label(self) -> str:
        """How messages name it: ``planner 'greedy'``."""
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


def _registered_capabilities(instance: Any, registry: Registry) -> PlannerCapabilities:
    """The capabilities of ``instance``: its own, else its spec's in ``registry``, else the defaults.

    A registered spec counts only if its factory is the instance's own class.
    """
    own = getattr(instance, "capabilities", None)
    if isinstance(own, PlannerCapabilities):
        return own
    name = getattr(instance, "name", None)
    found = registry.components("planner").get(name) if isinstance(name, str) else None
    if found is not None and found.spec.factory is type(instance) and isinstance(found.spec, PlannerSpec):
        return found.spec.capabilities
    return PlannerCapabilities()


def _subject(component: Any, kind: str | None = None, registry: Registry | None = None) -> Subject:
    """Normalise a spec or an instance; ``kind`` is the one the caller needs, if any.

    An instance's planner capabilities are looked up in ``registry`` (default: the default
    registry).
    """
    if isinstance(component, Subject):
        subject = component
    elif isinstance(component, ComponentSpec):
        capabilities = component.capabilities if isinstance(component, PlannerSpec) else PlannerCapabilities()
        # A planner that takes an objective gets the default one, as the registry gives it.
        make = (
            functools.partial((registry or default_registry()).build, component)
            if capabilities.uses_objective
            else component.factory
        )
        subject = Subject(component.kind, component.name, make, capabilities)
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
        capabilities = (
            _registered_capabilities(component, registry or default_registry())
            if found == "planner"
            else PlannerCapabilities()
        )
        subject = Subject(
            found,
            name if isinstance(name, str) else type(component).__name__,
            functools.partial(copy.deepcopy, component),
            capabilities,
        )
    if kind is not None and subject.kind != kind:
        raise TypeError(f"this check needs a {kind.replace('_', ' ')}, got {subject.label}")
    return subject


def _build(subject: Subject) -> Any:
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


@dataclass(frozen=True)
class _Draw:
    """How a check draws its cases: the keywords ``max_examples``, ``seed`` and ``database``."""

    max_examples: int | None = None
    seed: int | None = None
    database: ExampleDatabase | None = None

    def __post_init__(self) -> None:
        if self.max_examples is not None:
            integer("max_examples", self.max_examples, minimum=1)
        if self.seed is not None:
            integer("seed", self.seed, minimum=0)
        if self.database is not None and not isinstance(self.database, ExampleDatabase):
            raise ConfigurationError(
                f"database must be a hypothesis ExampleDatabase or None, got {self.database!r}"
            )

    def settings(self) -> settings:
        """The active profile's settings with the kit's: no deadline, no explain phase, ``database``."""
        current = settings()
        options: dict[str, Any] = {
            # The explain phase re-runs the minimal case many times to annotate it; the kit
            # prints the case itself, so it is skipped (it dominated the time of a failure).
            "phases": tuple(phase for phase in current.phases if phase != Phase.explain),
            "deadline": None,
            "report_multiple_bugs": False,
            "suppress_health_check": [HealthCheck.too_slow, HealthCheck.data_too_large],
            "database": self.database,
        }
        if self.max_examples is not None:
            options["max_examples"] = self.max_examples
        return settings(current, **options)


@contextmanager
def _storage(database: ExampleDatabase | None) -> Iterator[None]:
    """Where hypothesis keeps its own files during a run: with no ``database``, a temporary
    directory removed afterwards.

    Besides examples, hypothesis caches what it reads of the caller's source under its home
    directory, ``.hypothesis`` in the working directory by default; a user who asks for a
    database accepts that, one who does not gets nothing written.
    """
    if database is not None:
        yield
        return
    home = storage_directory(intent_to_write=False).home_directory
    with tempfile.TemporaryDirectory(prefix="activeslam-kit-") as temporary:
        set_hypothesis_home_dir(temporary)
        try:
            yield
        finally:
            set_hypothesis_home_dir(home)


def _run(
    subject: Subject,
    check: str,
    cases: st.SearchStrategy[Any],
    prop: Callable[[Any], object],
    draw: _Draw,
    edge_cases: Iterable[Any] = (),
) -> None:
    """Run ``prop`` on ``edge_cases``, in order, then on drawn cases; a failure becomes a
    :class:`ConformanceError`."""

    def test(case: Any) -> None:
        try:
            prop(case)
        except _Violation as violation:
            raise _Falsified(str(violation), _describe(case)) from None
        except HypothesisException:
            raise
        except Exception as exc:
            raise _Falsified(f"raised {type(exc).__name__}: {exc}", _describe(case)) from exc

    name = f"{check}__{subject.kind}__{subject.name}"
    test.__name__ = test.__qualname__ = name
    # hypothesis keys its database and derandomised draw by the test's source, the same for
    # every check; this extra digest is how its pytest plugin keeps parametrised cases apart.
    test._hypothesis_internal_add_digest = name.encode()  # type: ignore[attr-defined]
    runner = given(cases)(test)
    # hypothesis runs explicit examples last-added first.
    for case in reversed(list(edge_cases)):
        runner = example(case)(runner)
    runner = settings(draw.settings())(runner)
    if draw.seed is not None:
        runner = fixed_seed(draw.seed)(runner)
    try:
        with _storage(draw.database):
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
                lines.append(f"{key}.mean = {_text(value.mean)}")
                lines.append(f"{key}.cov = {_text(value.cov)}")
                lines.append(f"{key}.landmark_ids = {value.landmark_ids!r}")
            elif isinstance(value, PlanningProblem):
                lines.append(f"{key}.controls (U) = {_text(value.controls)}")
                lines.append(f"{key}.motion = {_describe_model(value.motion)}")
                lines.append(f"{key}.sensor = {_describe_model(value.sensor)}")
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
    applies: Callable[[Subject], bool]
    """Whether it applies to a component (as the kit normalises it: kind, name, capabilities)."""
    when: str
    """When it applies, in words: ``always``, ``looks_ahead``, ``not stochastic`` or
    ``has diagonal_weights``."""

    @property
    def summary(self) -> str:
        """The first paragraph of the check's docstring: the property it holds, on one line."""
        first = (self.function.__doc__ or "").strip().split("\n\n")[0]
        return " ".join(first.split())


_CHECKS: dict[str, Check] = {}


def _always(subject: Subject) -> bool:
    return True


def _register(
    kind: str, applies: Callable[[Subject], bool] = _always, when: str = "always"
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


def checks_for(component: Any, *, registry: Registry | None = None) -> list[Check]:
    """The checks that apply to ``component`` (a spec or an instance), by kind and capabilities.

    An instance's capabilities not its own are looked up in ``registry`` (default: the
    default registry).
    """
    subject = _subject(component, registry=registry)
    return [check for check in registered_checks(subject.kind) if check.applies(subject)]


# --------------------------------------------------------------------------------------
# Planner checks


def _edge_covariance(size: int, scale: float) -> Array:
    """A fixed positive-definite ``size``-square matrix with no zero entry: ``scale (D + 0.1·11ᵀ)``
    with ``D`` diagonal from 0.5 to 2."""
    return scale * (np.diag(np.linspace(0.5, 2.0, size)) + 0.1 * np.ones((size, size)))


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
    registered in ``registry``; :data:`DEFAULT_OBJECTIVE` when it has none.
    """
    objective = getattr(planner, "objective", None)
    if objective is None:
        return (
            registry.create("objective", DEFAULT_OBJECTIVE),
            f"{DEFAULT_OBJECTIVE!r}, assumed because the planner has no objective attribute",
        )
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


def _static_check(subject: Subject, check: str, model: Any, attribute: str, dim: int) -> None:
    try:
        value = getattr(model, attribute)
    except Exception as exc:
        raise ConformanceError(
            subject.label, (check,), f"{attribute} raised {type(exc).__name__}: {exc}"
        ) from exc
    problem = _covariance_problem(value, dim, attribute)
    if problem:
        raise ConformanceError(subject.label, (check,), problem, f"{attribute} = {_text(np.asarray(value))}")


CONTROL_BOUND = 2.0
"""Each component of the controls the motion checks draw lies within ±this (unless given
``controls``)."""

NOISE_BOUND = 0.3
"""Each component of the noise the motion checks draw lies within ±this."""


def _controls_for(model: Any, controls: st.SearchStrategy[Array] | None) -> st.SearchStrategy[Array]:
    """``controls``, else half corner controls (:func:`_corner_controls`), half uniform in
    ±:data:`CONTROL_BOUND`."""
    if controls is not None:
        return controls
    uniform = hnp.arrays(float, (int(model.control_dim),), elements=st.floats(-CONTROL_BOUND, CONTROL_BOUND))
    return st.one_of(uniform, st.sampled_from(_corner_controls(int(model.control_dim))))


def _corner_controls(dim: int) -> list[Array]:
    """Zero; every component at +bound, and every one at −bound; each component alone at
    ±bound (for the unicycle: standing still, turning on the spot either way, and full
    speed backwards and forwards, straight and turning)."""
    corners = [np.zeros(dim), np.full(dim, CONTROL_BOUND), np.full(dim, -CONTROL_BOUND)]
    for index in range(dim):
        for sign in (1.0, -1.0):
            corner = np.zeros(dim)
            corner[index] = sign * CONTROL_BOUND
            corners.append(corner)
    return corners


def _noise_for(model: Any) -> st.SearchStrategy[Array]:
    return hnp.arrays(float, (int(model.noise_dim),), elements=st.floats(-NOISE_BOUND, NOISE_BOUND))


def _edge_poses() -> list[Array]:
    """A pose at each of :data:`~activeslam.testing.strategies.EDGE_HEADINGS`."""
    return [np.array([1.0, -2.0, heading]) for heading in strategies.EDGE_HEADINGS]


def _motion_edge_cases(model: Any, controls: st.SearchStrategy[Array] | None) -> list[_Case]:
    """Every edge pose with every corner control (none when ``controls`` is given), and the
    noise at ±:data:`NOISE_BOUND` pushing the heading the way it already points, so that a
    turn crosses ±π."""
    if controls is not None:
        return []
    noise_dim = int(model.noise_dim)
    return [
        _Case(pose=pose, control=control, noise=np.full(noise_dim, math.copysign(NOISE_BOUND, pose[2])))
        for pose in _edge_poses()
        for control in _corner_controls(int(model.control_dim))
    ]


@_register("motion_model")
def check_motion_noise_cov_symmetric_psd(
    motion_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    controls: st.SearchStrategy[Array] | None = None,
) -> None:
    """``noise_cov`` Σ is a finite, symmetric, positive semi-definite ``noise_dim`` square matrix."""
    subject = _subject(motion_model, "motion_model")
    model = _build(subject)
    _static_check(subject, "check_motion_noise_cov_symmetric_psd", model, "noise_cov", int(model.noise_dim))


@_register("motion_model")
def check_motion_step_conventions(
    motion_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    controls: st.SearchStrategy[Array] | None = None,
) -> None:
    """``step`` returns a finite ``[x, y, φ]`` with φ in (−π, π]; ``noise=None`` means zero noise.

    Every pose at the wrap is stepped with every corner control (zero, negative and full
    speeds and turns) before drawn cases, half of which are at the wrap too.
    """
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
    edge_cases = _motion_edge_cases(model, controls)
    _run(
        subject, "check_motion_step_conventions", cases, prop, _Draw(max_examples, seed, database), edge_cases
    )


@_register("motion_model")
def check_motion_jacobians_match_finite_differences(
    motion_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    controls: st.SearchStrategy[Array] | None = None,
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
    edge_cases = [_Case(pose=case.pose, control=case.control) for case in _motion_edge_cases(model, controls)]
    _run(
        subject,
        "check_motion_jacobians_match_finite_differences",
        cases,
        prop,
        _Draw(max_examples, seed, database),
        edge_cases,
    )


BATCH_SHAPES = ((2, 3), (1, 2), (3, 1), (1, 1))
"""The batch shapes ``(b1, b2)`` of the batch checks: unequal axes either way round, and one."""

BATCH_SPREAD = 8.0
"""How far behind the first pose of a sensor batch the others may lie, in metres."""


@_register("motion_model")
def check_motion_batch_matches_single(
    motion_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    controls: st.SearchStrategy[Array] | None = None,
) -> None:
    """``step`` and ``jacobians`` on a ``(b1, b2)`` batch equal the calls one pose at a time.

    Every shape of :data:`BATCH_SHAPES` is drawn; the edge pose and corner control cases
    run first as one ``(b, 1)`` batch (when ``controls`` is not given).
    """
    subject = _subject(motion_model, "motion_model")
    model = _build(subject)
    noise_dim, control_dim = int(model.noise_dim), int(model.control_dim)

    pose_strategy, control_strategy = strategies.poses(), _controls_for(model, controls)
    noise_strategy = _noise_for(model)

    def batch(shape: tuple[int, ...], poses: list[Array], controls: list[Array], noise: list[Array]) -> _Case:
        return _Case(
            poses=np.array(poses).reshape(*shape, ROBOT_DIM),
            controls=np.array(controls).reshape(*shape, control_dim),
            noise=np.array(noise).reshape(*shape, noise_dim),
        )

    @st.composite
    def cases(draw: st.DrawFn) -> _Case:
        shape = draw(st.sampled_from(BATCH_SHAPES))
        count = shape[0] * shape[1]
        return batch(
            shape,
            [draw(pose_strategy) for _ in range(count)],
            [draw(control_strategy) for _ in range(count)],
            [draw(noise_strategy) for _ in range(count)],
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

    singles = _motion_edge_cases(model, controls)
    edge_cases = (
        [
            batch(
                (len(singles), 1),
                [case.pose for case in singles],
                [case.control for case in singles],
                [case.noise for case in singles],
            )
        ]
        if singles
        else []
    )
    _run(
        subject,
        "check_motion_batch_matches_single",
        cases(),
        prop,
        _Draw(max_examples, seed, database),
        edge_cases,
    )


EDGE_LANDMARKS = (
    (2.0, 0.0),
    (4.0, math.pi - strategies.NEAR_WRAP),
    (7.0, 0.5 * math.pi),
    (11.0, -0.5 * math.pi + 0.3),
    (15.0, 0.2),
)
"""Landmarks of the sensor checks' edge cases as (distance, bearing): ahead, just short of
dead astern (where a bearing crosses ±π), abeam; 2 m to 15 m out, so that a range limit
from 2 m to 15 m has landmarks on both sides."""


def _sensor_cases() -> st.SearchStrategy[_Case]:
    """A pose and 1 to 5 landmarks 1 m to 15 m from it."""
    pose_strategy, layouts = strategies.poses(), strategies.landmark_layouts(min_landmarks=1)

    @st.composite
    def cases(draw: st.DrawFn) -> _Case:
        pose = draw(pose_strategy)
        return _Case(pose=pose, landmarks=pose[:2] + draw(layouts))

    return cases()


def _around(pose: Array, distances: Iterable[float], angles: Iterable[float]) -> Array:
    """Landmarks at ``distances`` from ``pose`` in the directions ``pose[2] + angles``."""
    return np.array(
        [
            pose[:2] + distance * np.array([math.cos(pose[2] + angle), math.sin(pose[2] + angle)])
            for distance, angle in zip(distances, angles, strict=True)
        ]
    )


def _sensor_edge_cases() -> list[_Case]:
    """:data:`EDGE_LANDMARKS` seen from each edge pose."""
    distances, bearings = zip(*EDGE_LANDMARKS, strict=True)
    return [_Case(pose=pose, landmarks=_around(pose, distances, bearings)) for pose in _edge_poses()]


def _sensor_run(subject: Subject, check: str, prop: Callable[[_Case], object], draw: _Draw) -> None:
    """Run ``prop`` on the sensor edge cases, then on drawn poses and landmarks."""
    _run(subject, check, _sensor_cases(), prop, draw, _sensor_edge_cases())


@_register("sensor_model")
def check_sensor_noise_cov_symmetric_psd(
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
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
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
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

    _sensor_run(
        subject, "check_sensor_jacobians_match_finite_differences", prop, _Draw(max_examples, seed, database)
    )


@_register("sensor_model")
def check_inverse_jacobians_match_finite_differences(
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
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

    _sensor_run(
        subject, "check_inverse_jacobians_match_finite_differences", prop, _Draw(max_examples, seed, database)
    )


@_register("sensor_model")
def check_sensor_batch_matches_single(
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """``observe``, ``jacobians``, ``visible``, ``inverse`` and ``inverse_jacobians`` on a batch
    of poses equal the calls one pose at a time.

    The landmarks lie ahead of the first pose along a direction ``e`` (within ±90° of it),
    1 m to 15 m out, and the other poses up to :data:`BATCH_SPREAD` behind it along ``e``
    with any heading, so every landmark is at least as far from each pose as from the first,
    and a range limit between the near and the far distances sees a landmark from some
    poses of the batch and not from others. Every shape of :data:`BATCH_SHAPES` is drawn.
    """
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)
    k = int(model.obs_dim)

    def batch(
        first: Array, direction: float, ahead: Array, behind: list[float], headings: list[float]
    ) -> _Case:
        """``ahead`` rows are (distance, angle from ``direction``) of the landmarks."""
        e = np.array([math.cos(direction), math.sin(direction)])
        landmarks = _around(np.array([*first[:2], direction]), ahead[:, 0], ahead[:, 1])
        others = [
            np.array([*(first[:2] - t * e), heading]) for t, heading in zip(behind, headings, strict=True)
        ]
        return _Case(poses=np.array([first, *others]), landmarks=landmarks)

    def shaped(case: _Case, shape: tuple[int, int]) -> _Case:
        return _Case(poses=case.poses.reshape(*shape, ROBOT_DIM), landmarks=case.landmarks)

    @st.composite
    def cases(draw: st.DrawFn) -> _Case:
        shape = draw(st.sampled_from(BATCH_SHAPES))
        others = shape[0] * shape[1] - 1
        ahead = np.array(
            [
                [draw(st.floats(1.0, 15.0)), draw(st.floats(-0.5 * math.pi, 0.5 * math.pi))]
                for _ in range(draw(st.integers(1, 5)))
            ]
        )
        return shaped(
            batch(
                draw(strategies.poses()),
                draw(strategies.headings()),
                ahead,
                [draw(st.floats(0.0, BATCH_SPREAD)) for _ in range(others)],
                [draw(strategies.headings()) for _ in range(others)],
            ),
            shape,
        )

    distances = [distance for distance, _ in EDGE_LANDMARKS]
    edge = batch(
        _edge_poses()[1],
        0.0,
        np.array([distances, [0.0, 0.4, -0.8, 1.2, -1.5]]).T,
        [0.5, 1.0, 3.0, 6.0, BATCH_SPREAD],
        [0.0, *strategies.EDGE_HEADINGS, 0.5 * math.pi],
    )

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

    _run(
        subject,
        "check_sensor_batch_matches_single",
        cases(),
        prop,
        _Draw(max_examples, seed, database),
        [shaped(edge, BATCH_SHAPES[0])],
    )


def _round_trip_error(model: Any, pose: Array, landmarks: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
    z = model.observe(pose, landmarks)
    recovered = np.asarray(model.inverse(pose, z), dtype=float)
    _require_shape("inverse(pose, observe(pose, landmarks))", recovered, landmarks.shape)
    scale = np.maximum(1.0, np.linalg.norm(landmarks, axis=-1))
    error = np.linalg.norm(recovered - landmarks, axis=-1) / scale
    seen = _require_shape("visible(pose, landmarks)", model.visible(pose, landmarks), landmarks.shape[:1])
    return recovered, error, np.asarray(seen, dtype=bool)


@_register("sensor_model")
def check_inverse_observation_round_trip(
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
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

    _sensor_run(subject, "check_inverse_observation_round_trip", prop, _Draw(max_examples, seed, database))


@_register("sensor_model")
def check_visibility_consistent_with_inverse(
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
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

    _sensor_run(
        subject, "check_visibility_consistent_with_inverse", prop, _Draw(max_examples, seed, database)
    )


# --------------------------------------------------------------------------------------
# Objective checks


_STATE_SIZES = tuple(ROBOT_DIM + LANDMARK_DIM * m for m in range(4))
"""Sizes of the covariances the objective checks draw: the robot and 0 to 3 landmarks."""

_COVARIANCES = {n: strategies.spd_matrices(n) for n in _STATE_SIZES}
_GAPS = {n: strategies.spd_matrices(n, min_eigenvalue=1e-4, max_eigenvalue=1.0) for n in _STATE_SIZES}

_EDGE_SCALES = (0.5, 1.0, 2.0, 3.0, 5.0, 8.0)
"""Scales of the fixed covariances in the objective checks' edge cases: one per batch element."""


@st.composite
def _cov_batches(draw: st.DrawFn, shapes: st.SearchStrategy[tuple[int, ...]]) -> Array:
    n = draw(st.sampled_from(_STATE_SIZES))
    shape = draw(shapes)
    covs = [draw(_COVARIANCES[n]) for _ in range(int(np.prod(shape)))]
    return np.array(covs).reshape(*shape, n, n)


def _edge_batches(shape: tuple[int, ...]) -> list[_Case]:
    """For each state size, a ``shape`` batch of fixed covariances of different scales."""
    count = int(np.prod(shape))
    return [
        _Case(covs=np.array([_edge_covariance(n, s) for s in _EDGE_SCALES[:count]]).reshape(*shape, n, n))
        for n in _STATE_SIZES
    ]


_SINGLE_BATCHES = st.integers(1, 3).map(lambda b: (b,))
"""Shapes ``(b,)`` of the batches the objective checks draw for one leading axis."""

_EDGE_SINGLE_SHAPE = (3,)


def _run_on_batches(subject: Subject, check: str, prop: Callable[[_Case], object], draw: _Draw) -> None:
    """Run ``prop`` on ``(b, n, n)`` batches: fixed ones of every state size, then drawn ones."""
    cases = st.builds(_Case, covs=_cov_batches(_SINGLE_BATCHES))
    _run(subject, check, cases, prop, draw, _edge_batches(_EDGE_SINGLE_SHAPE))


def _costs(objective: Any, covs: Array) -> Array:
    return np.asarray(objective(covs.copy()), dtype=float)


@_register("objective")
def check_objective_shapes(
    objective: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """Costs of a ``(b, n, n)`` batch of covariances have shape ``(b,)`` and are finite."""
    subject = _subject(objective, "objective")
    function = _build(subject)

    def prop(case: _Case) -> None:
        costs = _require_shape("the costs", _costs(function, case.covs), case.covs.shape[:1])
        if not np.all(np.isfinite(costs)):
            _fail(f"costs {costs.tolist()} of positive-definite covariances are not all finite")

    _run_on_batches(subject, "check_objective_shapes", prop, _Draw(max_examples, seed, database))


@_register("objective")
def check_objective_batch_matches_single(
    objective: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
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
        st.builds(_Case, covs=_cov_batches(st.sampled_from(BATCH_SHAPES))),
        prop,
        _Draw(max_examples, seed, database),
        _edge_batches(BATCH_SHAPES[0]),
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


def _loewner_edge_cases() -> list[_Case]:
    """For each state size, a fixed ``A`` and ``A`` plus ``I/2``, plus a gap in the heading's
    variance alone, and in the last state's alone."""
    cases = []
    for n in _STATE_SIZES:
        smaller = _edge_covariance(n, 1.0)
        for gap in (0.5 * np.eye(n), np.diag(np.eye(n)[2]), np.diag(np.eye(n)[-1])):
            cases.append(_Case(smaller=smaller, larger=smaller + gap))
    return cases


@_register("objective")
def check_objective_loewner_monotone(
    objective: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """Monotone under the Loewner order: if ``A ⪯ B`` then ``f(A) ≤ f(B)``."""
    subject = _subject(objective, "objective")
    function = _build(subject)

    def prop(case: _Case) -> None:
        costs = _costs(function, np.stack([case.smaller, case.larger]))
        low, high = float(costs[0]), float(costs[1])
        slack = MONOTONE_TOLERANCE * max(1.0, abs(low), abs(high))
        if not low <= high + slack:
            _fail(f"f(A) = {low!r} > f(B) = {high!r} although A ⪯ B (B − A is positive semi-definite)")

    _run(
        subject,
        "check_objective_loewner_monotone",
        _loewner_pairs(),
        prop,
        _Draw(max_examples, seed, database),
        _loewner_edge_cases(),
    )


def _has_diagonal_weights(subject: Subject) -> bool:
    """Whether the objective has ``diagonal_weights`` (one that cannot be built counts: the
    construction failure is then reported)."""
    try:
        return isinstance(_build(subject), DiagonalObjective)
    except ConformanceError:
        return True


@_register("objective", applies=_has_diagonal_weights, when="has diagonal_weights")
def check_objective_diagonal_weights(
    objective: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """Weights ``w = diagonal_weights(n)`` have shape ``(n,)`` and give ``f(P) = w · diag(P)``.

    For objectives with the optional ``diagonal_weights`` of
    :class:`~activeslam.planning.DiagonalObjective`, which the look-ahead engine uses in
    place of the objective: checked on ``(b, n, n)`` batches of every state size ``n``
    (the robot alone included); a size where it returns ``None`` is not checked.
    """
    subject = _subject(objective, "objective")
    function = _build(subject)

    def prop(case: _Case) -> None:
        covs = case.covs
        n = covs.shape[-1]
        weights = function.diagonal_weights(n)
        if weights is None:
            return
        weights = _require_shape(f"diagonal_weights({n})", weights, (n,)).astype(float)
        if not np.all(np.isfinite(weights)):
            _fail(f"diagonal_weights({n}) = {weights.tolist()} is not finite")
        costs = _require_shape("the costs", _costs(function, covs), covs.shape[:1])
        weighted = np.diagonal(covs, axis1=-2, axis2=-1) @ weights
        if not _close(weighted, costs, DIAGONAL_WEIGHTS_TOLERANCE):
            _fail(
                f"w · diag(P) = {weighted.tolist()} with w = diagonal_weights({n}) = {weights.tolist()}, "
                f"but f(P) = {costs.tolist()}"
            )

    _run_on_batches(subject, "check_objective_diagonal_weights", prop, _Draw(max_examples, seed, database))


# --------------------------------------------------------------------------------------
# Running every check that applies


def _expected(
    subject: Subject, expected_failed_checks: Mapping[str, str] | None, applicable: Iterable[Check]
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
    subject = _subject(component, kind, options.get("registry"))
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


def _draw_options(
    max_examples: int | None, seed: int | None, database: ExampleDatabase | None
) -> dict[str, Any]:
    """The keywords that say how every check draws, checked at once."""
    _Draw(max_examples, seed, database)
    return {"max_examples": max_examples, "seed": seed, "database": database}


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


def check_motion_model(
    motion_model: Any,
    *,
    expected_failed_checks: Mapping[str, str] | None = None,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    controls: st.SearchStrategy[Array] | None = None,
) -> list[CheckOutcome]:
    """Run every motion-model check on ``motion_model`` (a :class:`MotionModelSpec` or instance).

    :param controls: a strategy of single controls ``(control_dim,)`` (default: each
        component uniform in ±2, half of them corners such as zero or negative speed, and
        fixed edge cases).
    :returns: the outcome of every check; :class:`ConformanceError` lists the failures.
    """
    options = {**_draw_options(max_examples, seed, database), "controls": controls}
    return _run_all(motion_model, "motion_model", expected_failed_checks, options)


def check_sensor_model(
    sensor_model: Any,
    *,
    expected_failed_checks: Mapping[str, str] | None = None,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> list[CheckOutcome]:
    """Run every sensor-model check on ``sensor_model`` (a :class:`SensorModelSpec` or instance).

    :returns: the outcome of every check; :class:`ConformanceError` lists the failures.
    """
    options = _draw_options(max_examples, seed, database)
    return _run_all(sensor_model, "sensor_model", expected_failed_checks, options)


def check_objective(
    objective: Any,
    *,
    expected_failed_checks: Mapping[str, str] | None = None,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> list[CheckOutcome]:
    """Run every objective check that applies to ``objective`` (an :class:`ObjectiveSpec`, an
    objective or a plain function of covariances).

    :returns: the outcome of every check; :class:`ConformanceError` lists the failures.
    """
    options = _draw_options(max_examples, seed, database)
    return _run_all(objective, "objective", expected_failed_checks, options)


def _component_id(subject: Subject) -> str:
    return f"{subject.kind}-{subject.name}"


def parametrize_with_checks(
    components: Iterable[Any],
    *,
    expected_failed_checks: Mapping[str, str] | Callable[[Any], Mapping[str, str] | None] | None = None,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    registry: Registry | None = None,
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
    :param seed: the seed of hypothesis's draw, as for :func:`check_planner`.
    :param database: a hypothesis example database (default: none).
    :param registry: where planners' names are looked up, as for :func:`check_planner`.
    :returns: the pytest mark.
    """
    import pytest

    given = {k: v for k, v in _draw_options(max_examples, seed, database).items() if v is not None}
    params = []
    seen: dict[str, int] = {}
    for component in components:
        subject = _subject(component, registry=registry)
        base = _component_id(subject)
        seen[base] = seen.get(base, 0) + 1
        label = base if seen[base] == 1 else f"{base}#{seen[base]}"
        applicable = checks_for(subject)
        wanted = (
            expected_failed_checks(component) if callable(expected_failed_checks) else expected_failed_checks
        )
        expected = _expected(subject, wanted, applicable)
        options = {**given, "registry": registry} if subject.kind == "planner" and registry else given
        for check in applicable:
            function = functools.partial(check.function, **options) if options else check.function
            marks = (
                [pytest.mark.xfail(reason=expected[check.name], raises=ConformanceError, strict=True)]
                if check.name in expected
                else []
            )
            params.append(pytest.param(component, function, marks=marks, id=f"{label}-{check.name}"))
    return pytest.mark.parametrize(("component", "check"), params)
