"""What a plugin hands to activeslam: one spec per component it adds."""

from __future__ import annotations

import functools
import inspect
import re
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any, ClassVar

from .options import REQUIRED, Option

__all__ = [
    "REQUIRED",
    "SPEC_TYPES",
    "ComponentSpec",
    "MotionModelSpec",
    "ObjectiveSpec",
    "PlannerCapabilities",
    "PlannerSpec",
    "SensorModelSpec",
    "factory_options",
]

_NAME = re.compile(r"^[a-z][a-z0-9_\-]*$")


@functools.lru_cache(maxsize=256)
def _cached_signature(factory: Callable[..., Any]) -> inspect.Signature:
    return inspect.signature(factory)


def signature_of(factory: Callable[..., Any]) -> inspect.Signature:
    """``inspect.signature(factory)``, kept per factory: a study builds the same few
    components for every run, and reading a class's signature costs more than building it."""
    try:
        return _cached_signature(factory)
    except TypeError:  # an unhashable callable
        return inspect.signature(factory)


def factory_options(factory: Callable[..., Any]) -> list[Option]:
    """The keyword options a factory takes, in its signature's order: each as declared
    (:class:`~activeslam.options.Option` attributes of a
    :class:`~activeslam.options.Configurable`), else, for a factory that declares nothing,
    as its signature gives it (kind ``any``: a default, no bounds, no doc; the factory
    checks the value itself)."""
    declared: Mapping[str, Option] = getattr(factory, "declared_options", {})
    found = []
    for name, parameter in signature_of(factory).parameters.items():
        if parameter.kind not in (parameter.POSITIONAL_OR_KEYWORD, parameter.KEYWORD_ONLY):
            continue
        option = declared.get(name)
        if option is None:
            found.append(Option("any", parameter.default, name=name))
        elif parameter.default is option.default:
            found.append(option)
        else:  # a subclass's own constructor gives the declared option another default
            found.append(replace(option, default=parameter.default))
    return found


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

    def options(self) -> list[Option]:
        """The options its factory takes, as declared (see :func:`factory_options`)."""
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
