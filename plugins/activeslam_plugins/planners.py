"""Built-in planners."""

from __future__ import annotations

import time
from typing import Any

from activeslam import hookimpl
from activeslam.belief import Belief
from activeslam.errors import ConfigurationError
from activeslam.options import integer
from activeslam.planning import PlanningProblem, PlanResult
from activeslam.specs import PlannerCapabilities, PlannerSpec


class Circular:
    """The baseline path: the same control from ``U`` at every step (a circle for a unicycle)."""

    name = "circular"

    def __init__(self, index: Any = 0) -> None:
        self.index = integer("index", index)

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """Always row ``index`` of ``U`` (negative indices count from the end)."""
        started = time.perf_counter()
        count = problem.controls.shape[0]
        if not -count <= self.index < count:
            raise ConfigurationError(f"circular: index {self.index} is outside the {count} controls of U")
        return PlanResult.from_indices(
            problem,
            (self.index % count,),
            objective=None,
            nodes=0,
            seconds=time.perf_counter() - started,
        )


@hookimpl
def activeslam_register_planners() -> list[PlannerSpec]:
    """The built-in planners."""
    return [
        PlannerSpec(
            "circular",
            Circular,
            "baseline: one constant control from U (option index)",
            PlannerCapabilities(looks_ahead=False, stochastic=False),
        ),
    ]
