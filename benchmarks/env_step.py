"""Time per step of the Gymnasium environment against ``simulate`` with ``circular``.

    python benchmarks/env_step.py --json env-step.json [--repeats R]

One episode on each side, the same scenario, seed and run length: ``simulate(scenario,
circular, seed=s)``, and ``gymnasium.make("activeslam/ActiveSlam-v0", ...)`` reset with
``s`` and stepped with the row ``circular`` applies (``env``), or with
``planner_policy(circular)`` choosing each action (``env + policy``; it rebuilds the belief
from the step's ``info`` and plans, as ``simulate`` plans). Each side's time covers the
whole episode (``reset`` and the steps; ``simulate``'s setup and steps) over its steps,
as the process's CPU time (BLAS pinned to one thread, so the wall time of an idle
machine; on a shared one the wall time mostly measures the neighbours). Sides
interleaved, medians of ``R`` repetitions, their ratios to ``simulate``.
"""

from __future__ import annotations

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import statistics
import time
from collections.abc import Callable
from pathlib import Path

import gymnasium
import numpy as np

from activeslam import get_planner, load_scenario, simulate
from activeslam.env import ENV_ID, planner_policy

CASES = [("paper-3", 50), ("paper-7", 50), ("world-35", 200)]
"""(scenario, steps)."""
INDEX = 2
"""The row of ``U`` that ``circular`` applies at every step."""
SEED = 0


def simulate_seconds(scenario_name: str, steps: int) -> tuple[float, np.ndarray]:
    scenario = load_scenario(scenario_name)
    started = time.process_time()
    run = simulate(scenario, get_planner("circular", index=INDEX), steps=steps, seed=SEED)
    return time.process_time() - started, run.final_belief.cov


def env_seconds(env: gymnasium.Env, choose: Callable[[object, dict], object]) -> tuple[float, np.ndarray]:
    started = time.process_time()
    observation, info = env.reset(seed=SEED)
    terminated = False
    while not terminated:
        observation, _, terminated, _, info = env.step(choose(observation, info))
    return time.process_time() - started, info["belief"]["cov"]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the rows to this file")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    rows = []
    for name, steps in CASES:
        env = gymnasium.make(ENV_ID, scenario=name, steps=steps)
        policy = planner_policy(get_planner("circular", index=INDEX))
        sides: dict[str, Callable[[], tuple[float, np.ndarray]]] = {
            "simulate": lambda name=name, steps=steps: simulate_seconds(name, steps),
            "env": lambda env=env: env_seconds(env, lambda observation, info: INDEX),
            "env + policy": lambda env=env, policy=policy: env_seconds(env, policy),
        }
        finals = {side: measure()[1] for side, measure in sides.items()}  # warm, and the same run
        for side, final in finals.items():
            if not np.array_equal(final, finals["simulate"]):
                raise SystemExit(f"{name}: the {side} episode is not simulate's run")
        times: dict[str, list[float]] = {side: [] for side in sides}
        for _ in range(args.repeats):
            for side, measure in sides.items():
                times[side].append(measure()[0] / steps)
        per_step = {side: statistics.median(values) for side, values in times.items()}
        row = {
            "scenario": name,
            "steps": steps,
            "simulate_step_us": 1e6 * per_step["simulate"],
            "env_step_us": 1e6 * per_step["env"],
            "env_policy_step_us": 1e6 * per_step["env + policy"],
            "env_ratio": per_step["env"] / per_step["simulate"],
            "env_policy_ratio": per_step["env + policy"] / per_step["simulate"],
        }
        rows.append(row)
        print(
            f"{name:<9} {steps:>4} steps: simulate {row['simulate_step_us']:.0f} µs/step, "
            f"env {row['env_step_us']:.0f} µs/step (ratio {row['env_ratio']:.2f}), "
            f"env + policy {row['env_policy_step_us']:.0f} µs/step (ratio {row['env_policy_ratio']:.2f})"
        )
    if args.json:
        document = {"repeats": args.repeats, "seed": SEED, "circular_index": INDEX, "rows": rows}
        args.json.write_text(json.dumps(document, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
