"""
Outside the paper's regime
==========================

Circular, greedy and MPC outside the built-in scenarios' regime, paired on common seeds::

    python examples/outside_regime.py examples/scenarios/noisy-odometry.toml --seeds 20 --steps 50
"""

# sphinx_gallery_thumbnail_path = "figures/simulate-paper-7-circular.png"

from __future__ import annotations

import argparse

from activeslam.experiments import RunSpec, mean_ci, paired, run_all

PLANNERS = {"circular": {"index": 2}, "greedy": {}, "hybrid": {"horizon": 3}}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[1])
    parser.add_argument("scenario")
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--steps", type=int, default=50)
    args = parser.parse_args()
    values = {}
    for name, options in PLANNERS.items():
        specs = [
            RunSpec(args.scenario, name, tuple(options.items()), args.steps, s) for s in range(args.seeds)
        ]
        values[name] = [r.final_trace_per_state for r in run_all(specs)]
        mean, low, high = mean_ci(values[name])
        print(f"{name:<9} trace(P)/M {mean:.5f} [{low:.5f}, {high:.5f}]")
    for a, b in (("hybrid", "greedy"), ("greedy", "circular"), ("hybrid", "circular")):
        row = paired(f"{a} vs {b}", values[a], values[b])
        print(
            f"{row['comparison']:<20} wins {100 * row['win_rate']:5.1f} %, "
            f"mean relative difference {100 * row['mean_relative_difference']:+.1f} %"
        )


if __name__ == "__main__":
    main()
