"""What every kind of check shares: errors and outcomes, the component being checked, how a
property runs under hypothesis, the check registry, helpers, and the runners.

- :class:`ConformanceError` and :class:`CheckOutcome`: what a check raises and reports;
- :class:`Subject`: a component as the kit checks it (kind, name, a factory, planner
  capabilities), from a spec or an instance;
- ``_run`` runs one property on fixed edge cases, then on drawn ones, and turns a failure
  into a :class:`ConformanceError` with its counter-example;
- ``_register`` adds a ``check_*`` function to the registry that :func:`registered_checks`
  and :func:`checks_for` read, in the order of :data:`KINDS` and then of definition;
- helpers more than one kind uses: fixed covariances, edge poses, batch shapes, shape and
  covariance tests;
- ``_run_all`` runs every check that applies to a component, with its
  ``expected_failed_checks``, for each kind's runner (``check_planner`` and so on);
  :func:`parametrize_with_checks` makes one pytest test per (component, check).
"""

from __future__ import annotations

import copy
import functools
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

from ...belief import Belief
from ...errors import ConfigurationError
from ...models import Array, MotionModel, SensorModel
from ...options import integer
from ...planning import Objective, PlanningProblem
from ...registry import Registry, default_registry
from ...specs import ComponentSpec, PlannerCapabilities, PlannerSpec
from .. import strategies
from ..numerics import (
    is_psd,
    is_symmetric,
)

KINDS = ("planner", "motion_model", "sensor_model", "objective")
"""Component kinds, as in :data:`activeslam.registry.HOOK_OF_KIND`."""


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
    """Every check of the kit, or those of one ``kind``, in the order they run: by kind as in
    :data:`KINDS`, then in the order their modules define them."""
    if kind is not None and kind not in KINDS:
        raise ConfigurationError(f"unknown component kind {kind!r}; known: {', '.join(KINDS)}")
    kinds = KINDS if kind is None else (kind,)
    return [check for each in kinds for check in _CHECKS.values() if check.kind == each]


def checks_for(component: Any, *, registry: Registry | None = None) -> list[Check]:
    """The checks that apply to ``component`` (a spec or an instance), by kind and capabilities.

    An instance's capabilities not its own are looked up in ``registry`` (default: the
    default registry).
    """
    subject = _subject(component, registry=registry)
    return [check for check in registered_checks(subject.kind) if check.applies(subject)]


# --------------------------------------------------------------------------------------
# Helpers more than one kind of check uses


def _edge_covariance(size: int, scale: float) -> Array:
    """A fixed positive-definite ``size``-square matrix with no zero entry: ``scale (D + 0.1·11ᵀ)``
    with ``D`` diagonal from 0.5 to 2."""
    return scale * (np.diag(np.linspace(0.5, 2.0, size)) + 0.1 * np.ones((size, size)))


def _edge_poses() -> list[Array]:
    """A pose at each of :data:`~activeslam.testing.strategies.EDGE_HEADINGS`."""
    return [np.array([1.0, -2.0, heading]) for heading in strategies.EDGE_HEADINGS]


BATCH_SHAPES = ((2, 3), (1, 2), (3, 1), (1, 1))
"""The batch shapes ``(b1, b2)`` of the batch checks: unequal axes either way round, and one."""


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
