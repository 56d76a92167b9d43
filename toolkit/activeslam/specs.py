"""What a plugin hands to activeslam: one spec per component it adds."""

from __future__ import annotations

import inspect
import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

_NAME = re.compile(r"^[a-z][a-z0-9_\-]*$")


DEFAULT_OBJECTIVE = "trace"
"""The name of the objective planners minimise unless told otherwise: ``trace(P_N|N)``,
the paper's. Runs, sweeps and the registry resolve it like any other name."""

_SECTION = re.compile(r"^(\s*)Parameters\s*\n\s*-{3,}\s*\n", re.MULTILINE)
_ENTRY = re.compile(r"^(?P<names>\*{0,2}[A-Za-z_][\w, ]*?)\s*(?::.*)?$")


@dataclass(frozen=True)
class OptionDoc:
    """One keyword option of a component's factory, for listings."""

    name: str
    default: Any
    """The default value, or :data:`REQUIRED` when the option must be given."""
    description: str
    """The first line of its entry in the factory's docstring, without reST literals
    (``""`` if undocumented)."""


REQUIRED: Any = inspect.Parameter.empty
"""The :attr:`OptionDoc.default` of an option without a default."""


def _parameter_lines(factory: Callable[..., Any]) -> dict[str, str]:
    """The first description line of each entry of the numpy-style ``Parameters`` section
    of the factory's docstring (for a class: its own, its ``__init__``'s, then its bases')."""
    owners = factory.__mro__ if inspect.isclass(factory) else (factory,)
    texts = [doc for owner in owners for doc in (owner.__doc__, getattr(owner, "__init__", owner).__doc__)]
    found: dict[str, str] = {}
    for text in (inspect.cleandoc(doc) for doc in texts if doc):
        match = _SECTION.search(text)
        if match is None:
            continue
        names: list[str] = []
        for line in text[match.end() :].splitlines():
            if not line.strip():
                continue
            if not line.startswith((" ", "\t")):
                entry = _ENTRY.match(line)
                if entry is None or line.rstrip().endswith("-" * 3):
                    break
                names = [n.strip().lstrip("*") for n in entry["names"].split(",")]
                continue
            for name in names:
                found.setdefault(name, line.strip().replace("``", ""))
            names = []
    return found


def factory_options(factory: Callable[..., Any]) -> list[OptionDoc]:
    """The keyword options a factory takes, with defaults and one-line descriptions."""
    described = _parameter_lines(factory)
    return [
        OptionDoc(name, parameter.default, described.get(name, ""))
        for name, parameter in inspect.signature(factory).parameters.items()
        if parameter.kind in (parameter.POSITIONAL_OR_KEYWORD, parameter.KEYWORD_ONLY)
    ]


@dataclass(frozen=True)
class PlannerCapabilities:
    """What a planner does, read by listings and the conformance kit."""

    looks_ahead: bool = False
    """Whether it evaluates predicted covariances (any planner but a fixed path)."""
    stochastic: bool = False
    """Whether the same input can give a different plan. A stochastic planner draws its
    randomness from the generator it is handed (:class:`~activeslam.planning.StochasticPlanner`)."""
    uses_objective: bool = False
    """Whether the factory takes an ``objective`` option (an
    :class:`~activeslam.planning.Objective`): the registry then resolves an objective's name
    given as that option, and runs and sweeps pass the run's objective through it."""
    discrete: bool = True
    """Whether its controls are rows of ``U`` (with ``sequence_indices``); a planner with
    ``discrete=False`` chooses controls inside the problem's box, and the
    conformance kit checks that instead."""


@dataclass(frozen=True)
class ComponentSpec:
    """A named factory of one component, with a one-line description."""

    kind: ClassVar[str] = "component"

    name: str
    factory: Callable[..., Any]
    description: str

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not _NAME.match(self.name):
            raise ValueError(
                f"{self.kind} name must be lower-case letters, digits, '_' or '-', got {self.name!r}"
            )
        if not callable(self.factory):
            raise TypeError(f"{self.kind} {self.name!r}: factory must be callable")
        if (
            not isinstance(self.description, str)
            or not self.description.strip()
            or ("\n" in self.description.strip())
        ):
            raise ValueError(f"{self.kind} {self.name!r}: description must be one line of text")

    def options(self) -> list[OptionDoc]:
        """The options its factory takes: defaults from the signature, one line each from the
        ``Parameters`` section of the factory's docstring (numpy style)."""
        return factory_options(self.factory)


@dataclass(frozen=True)
class MotionModelSpec(ComponentSpec):
    """Registers a :class:`~activeslam.models.MotionModel` factory."""

    kind: ClassVar[str] = "motion_model"


@dataclass(frozen=True)
class SensorModelSpec(ComponentSpec):
    """Registers a :class:`~activeslam.models.SensorModel` factory."""

    kind: ClassVar[str] = "sensor_model"


@dataclass(frozen=True)
class PlannerSpec(ComponentSpec):
    """Registers a :class:`~activeslam.planning.Planner` factory."""

    kind: ClassVar[str] = "planner"

    capabilities: PlannerCapabilities = field(default_factory=PlannerCapabilities)

    def options(self) -> list[OptionDoc]:
        """As :meth:`ComponentSpec.options`; an ``objective`` the registry fills in when it
        is not given shows :data:`DEFAULT_OBJECTIVE` as its default."""
        found = super().options()
        if not self.capabilities.uses_objective:
            return found
        return [
            OptionDoc(o.name, DEFAULT_OBJECTIVE, o.description) if o.name == "objective" else o for o in found
        ]


@dataclass(frozen=True)
class ObjectiveSpec(ComponentSpec):
    """Registers an objective: a function of a batch of covariances, lower is better."""

    kind: ClassVar[str] = "objective"

    label: str = ""
    """How tables and figures name it, e.g. ``trace(P)/M`` (default: its name)."""


SPEC_TYPES: tuple[type[ComponentSpec], ...] = (
    PlannerSpec,
    MotionModelSpec,
    SensorModelSpec,
    ObjectiveSpec,
)
"""Every kind of component, in the order listings show them."""
