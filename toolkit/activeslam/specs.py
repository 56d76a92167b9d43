"""What a plugin hands to activeslam: one spec per component it adds."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, ClassVar

_NAME = re.compile(r"^[a-z][a-z0-9_\-]*$")


@dataclass(frozen=True)
class PlannerCapabilities:
    """What a planner does, read by listings and the conformance kit."""

    looks_ahead: bool = False
    """Whether it evaluates predicted covariances (any planner but a fixed path)."""
    stochastic: bool = False
    """Whether the same input can give a different plan."""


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


SPEC_TYPES: tuple[type[ComponentSpec], ...] = (
    PlannerSpec,
    MotionModelSpec,
    SensorModelSpec,
    ObjectiveSpec,
)
"""Every kind of component, in the order listings show them."""
