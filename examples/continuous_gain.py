"""
The continuous refinement's gain, decision by decision
======================================================

How much does the continuous refinement gain over the discrete optimum, decision by decision?

Runs ``continuous`` closed loop on the boxed Table I scenarios and, at every decision,
compares the refined plan's predicted objective with the discrete optimum it started
from (both the engine's exact rollout over the same horizon); and counts the applied
controls that are not rows of ``U``.

    python examples/continuous_gain.py --seeds 5 --steps 50 --json gain.json
"""

# sphinx_gallery_thumbnail_path = "figures/fig1.png"

from __future__ import annotations

import argparse
import copy
import json
from typing import Any

import numpy as np

from activeslam import get_planner, load_scenario, simulate
from activeslam.planning import PlanResult


class Recording:
    """A planner that hands every decision of the planner it wraps to ``decisions``."""

    def __init__(self, planner: Any, decisions: list[PlanResult]) -> None:
        self.planner, self.decisions, self.name = planner, decisions, planner.name

    def __deepcopy__(self, memo: dict[int, Any]) -> Recording:
        """``simulate``'s private copy copies the planner and keeps the same ``decisions``."""
        return Recording(copy.deepcopy(self.planner, memo), self.decisions)

    def plan(self, belief: Any, steps_left: int, problem: Any) -> PlanResult:
        result = self.planner.plan(belief, steps_left, problem)
        self.decisions.append(result)
        return result


def measure(scenario_name: str, seeds: int, steps: int) -> dict[str, Any]:
    scenario = load_scenario(scenario_name)
    decisions: list[PlanResult] = []
    off_grid = []
    for seed in range(seeds):
        run = simulate(scenario, Recording(get_planner("continuous"), decisions), steps=steps, seed=seed)
        off_grid.append(run.control_indices == -1)
    discrete = np.array([d.details["discrete_objective"] for d in decisions])
    refined = np.array([d.objective for d in decisions])
    gain = (discrete - refined) / discrete
    return {
        "scenario": scenario_name,
        "decisions": len(decisions),
        "improved": int(np.sum(refined < discrete)),
        "applied_off_u_percent": 100 * float(np.mean(off_grid)),
        "mean_gain_percent": 100 * float(gain.mean()),
        "median_gain_percent": 100 * float(np.median(gain)),
        "max_gain_percent": 100 * float(gain.max()),
        "mean_iterations": float(np.mean([d.details["iterations"] for d in decisions])),
        "median_decision_ms": 1000 * float(np.median([d.seconds for d in decisions])),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=5)
    parser.add_argument("--steps", type=int, default=50)
    parser.add_argument("--json", metavar="FILE")
    args = parser.parse_args()
    rows = [measure(name, args.seeds, args.steps) for name in ("paper-3-box", "paper-7-box")]
    for row in rows:
        print(
            f"{row['scenario']}: {row['improved']}/{row['decisions']} decisions improved; gain over "
            f"the discrete optimum mean {row['mean_gain_percent']:.3f} %, "
            f"median {row['median_gain_percent']:.3f} %, "
            f"max {row['max_gain_percent']:.2f} %; {row['mean_iterations']:.1f} iterations, "
            f"{row['median_decision_ms']:.1f} ms per decision (median); "
            f"{row['applied_off_u_percent']:.1f} % of the applied controls not in U"
        )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as out:
            json.dump(rows, out, indent=2)


if __name__ == "__main__":
    main()
