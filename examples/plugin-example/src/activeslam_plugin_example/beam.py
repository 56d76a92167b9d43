"""Beam search over control sequences, scored by activeslam's look-ahead engine."""

from __future__ import annotations

import time

from activeslam import (
    Belief,
    PlannerCapabilities,
    PlannerSpec,
    PlanningProblem,
    PlanResult,
    hookimpl,
)
from activeslam.lookahead import LookaheadEngine
from activeslam.options import Configurable, Option, integer


class BeamSearch(Configurable):
    """Keeps the ``width`` best control sequences at each depth, up to ``horizon`` steps.

    A sequence is scored by the objective of its predicted covariance (the engine's
    rollout); ties go to the lexicographically first sequence. With a width of
    ``len(U) ** (horizon - 1)`` or more it is an exhaustive search.
    """

    name = "beam_search"
    width = Option("integer", 3, "Sequences kept at each depth.", minimum=1)
    horizon = Option("integer", 3, "Steps searched (fewer near the end of the run).", minimum=1)
    objective = Option("objective", doc="What a sequence is scored by (by name through the registry).")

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
