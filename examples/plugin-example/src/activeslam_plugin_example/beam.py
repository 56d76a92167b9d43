"""Beam search over control sequences, scored by activeslam's look-ahead engine."""

from __future__ import annotations

import time
from typing import Any

from activeslam import (
    Belief,
    Objective,
    PlannerCapabilities,
    PlannerSpec,
    PlanningProblem,
    PlanResult,
    hookimpl,
)
from activeslam.lookahead import LookaheadEngine
from activeslam.options import integer


class BeamSearch:
    """Keeps the ``width`` best control sequences at each depth, up to ``horizon`` steps.

    A sequence is scored by the objective of its predicted covariance (the engine's
    rollout); ties go to the lexicographically first sequence. With a width of
    ``len(U) ** (horizon - 1)`` or more it is an exhaustive search.

    Parameters
    ----------
    width : int
        Sequences kept at each depth.
    horizon : int
        Steps searched (fewer near the end of the run).
    objective : Objective
        What a sequence is scored by; through the registry, a name, by default trace(P).
    """

    name = "beam_search"

    def __init__(self, width: Any = 3, horizon: Any = 3, *, objective: Objective) -> None:
        self.width = integer("width", width, minimum=1)
        self.horizon = integer("horizon", horizon, minimum=1)
        self.objective = objective

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """The best sequence the beam finds over ``min(horizon, steps_left)`` steps."""
        started = time.perf_counter()
        steps_left = integer("steps_left", steps_left, minimum=1)
        engine = LookaheadEngine(problem, self.objective)
        count = problem.controls.shape[0]
        beam: list[tuple[float, tuple[int, ...]]] = [(0.0, ())]
        nodes = 0
        for _ in range(min(self.horizon, steps_left)):
            scored = []
            for _, prefix in beam:
                for index in range(count):
                    sequence = (*prefix, index)
                    scored.append((engine.evaluate(belief, sequence), sequence))
                    nodes += len(sequence)
            beam = sorted(scored)[: self.width]
        best_value, best = beam[0]
        return PlanResult.from_indices(
            problem, best, objective=best_value, nodes=nodes, seconds=time.perf_counter() - started
        )


@hookimpl
def activeslam_register_planners() -> list[PlannerSpec]:
    """The beam-search planner."""
    return [
        PlannerSpec(
            "beam_search",
            BeamSearch,
            "beam search of width W over N steps, scored by the look-ahead engine",
            PlannerCapabilities(looks_ahead=True, stochastic=False, uses_objective=True),
        )
    ]
