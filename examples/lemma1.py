"""
Lemma 1 beyond N = 2, measured
==============================

How often does Lemma 1 hold beyond N = 2? Measures tr(P^new) ≤ tr(P^Nstep) over seeds.

The paper proves Lemma 1 (the shrinking-horizon MPC ends no worse than the open-loop
N-step plan) for N = 2 and sketches an induction for larger N. This script runs both
planners on the same seeds (common random numbers, truth noise on) and counts::

    python examples/lemma1.py --seeds 100 --json lemma1.json
"""

# sphinx_gallery_thumbnail_path = "figures/trace.png"

from __future__ import annotations

import argparse
import json

import numpy as np
from tqdm import tqdm

from activeslam import get_planner, load_scenario, simulate

TOLERANCE = 1e-9
"""Relative slack for round-off when comparing the two final traces."""


def measure(scenario_name: str, horizon: int, seeds: int) -> dict:
    scenario = load_scenario(scenario_name)
    mpc, nstep = [], []
    for seed in tqdm(range(seeds), desc=f"{scenario_name} N={horizon}", leave=False, disable=None):
        mpc.append(simulate(scenario, get_planner("mpc"), steps=horizon, seed=seed).final_trace)
        nstep.append(simulate(scenario, get_planner("nstep"), steps=horizon, seed=seed).final_trace)
    mpc_a, nstep_a = np.array(mpc), np.array(nstep)
    holds = mpc_a <= nstep_a * (1 + TOLERANCE)
    relative = (mpc_a - nstep_a) / nstep_a
    return {
        "scenario": scenario_name,
        "horizon": horizon,
        "seeds": seeds,
        "holds": int(holds.sum()),
        "fraction_holds": float(holds.mean()),
        "mean_relative_difference": float(relative.mean()),
        "worst_relative_difference": float(relative.max()),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    parser.add_argument("--seeds", type=int, default=100)
    parser.add_argument("--horizons", default="2,3,4,5")
    parser.add_argument("--scenarios", default="paper-3,paper-7")
    parser.add_argument("--json", metavar="FILE", help="also write the rows as JSON")
    args = parser.parse_args()
    rows = [
        measure(name, int(h), args.seeds)
        for name in args.scenarios.split(",")
        for h in args.horizons.split(",")
    ]
    print(f"{'scenario':<9} {'N':>2} {'mpc <= nstep':>13} {'mean rel. diff':>15} {'worst':>9}")
    for r in rows:
        print(
            f"{r['scenario']:<9} {r['horizon']:>2} {r['holds']:>6}/{r['seeds']:<6} "
            f"{100 * r['mean_relative_difference']:>14.3f}% {100 * r['worst_relative_difference']:>8.3f}%"
        )
    if args.json:
        with open(args.json, "w", encoding="utf-8") as handle:
            json.dump(rows, handle, indent=2)


if __name__ == "__main__":
    main()
