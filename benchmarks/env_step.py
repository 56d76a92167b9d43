"""Time per step of the Gymnasium environment against ``simulate`` with ``circular``.

    python benchmarks/env_step.py --json env-step.json [--repeats R]

One episode on each side, the same scenario, seed and run length: ``simulate(scenario,
circular, seed=s)``, and ``gymnasium.make("activeslam/ActiveSlam-v0", ...)`` reset with
``s`` and stepped with the row ``circular`` applies (``env``), or with
``planner_policy(circular)`` choosing each action (``env + policy``; it rebuilds the belief
from the step's ``info`` and plans, as ``simulate`` plans). Each side's time covers the
whole episode (``reset`` and the steps; ``simulate``'s setup and steps) over its steps,
as the process's CPU time (BLAS pinned to one thread, so the wall time of an idle
machine; on a shared one the wall time mostly measures the neighbours). In each of ``R``
repetitions the three sides run back to back, each first in turn; each side's median
time per step, and the median and quartiles of its ratio to ``simulate`` within a
repetition (paired, so that a stretch of heavy load on the machine slows both).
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
from typing import Any

import gymnasium
import numpy as np

from activeslam import get_planner, load_scenario, simulate
from activeslam.env import ENV_ID, planner_policy

CASES = [("paper-3", 50), ("paper-7", 50), ("world-35", 200)]
"""(scenario, steps)."""
INDEX = 2
"""The row of ``U`` that ``circular`` applies at every step."""
SEED = 0
KEYS = {"simulate": "simulate", "env": "env", "env + policy": "env_policy"}
"""Each side's name in the JSON rows."""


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
    parser.add_argument("--repeats", type=int, default=31)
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
        order = list(sides)
        for repeat in range(args.repeats):
            for side in order[repeat % 3 :] + order[: repeat % 3]:  # each side first in turn
                times[side].append(sides[side]()[0] / steps)
        per_step = {side: statistics.median(values) for side, values in times.items()}
        row: dict[str, Any] = {"scenario": name, "steps": steps}
        row |= {f"{KEYS[side]}_step_us": 1e6 * per_step[side] for side in sides}
        for side in ("env", "env + policy"):
            paired = [t / s for t, s in zip(times[side], times["simulate"], strict=True)]
            quartiles = statistics.quantiles(paired, n=4)
            row[f"{KEYS[side]}_ratio"] = statistics.median(paired)
            row[f"{KEYS[side]}_ratio_quartiles"] = [quartiles[0], quartiles[2]]
        rows.append(row)
        print(
            f"{name:<9} {steps:>4} steps: simulate {row['simulate_step_us']:.0f} µs/step, "
            f"env {row['env_step_us']:.0f} µs/step (ratio {row['env_ratio']:.2f}, quartiles "
            f"{'-'.join(f'{q:.2f}' for q in row['env_ratio_quartiles'])}), env + policy "
            f"{row['env_policy_step_us']:.0f} µs/step (ratio {row['env_policy_ratio']:.2f}, quartiles "
            f"{'-'.join(f'{q:.2f}' for q in row['env_policy_ratio_quartiles'])})"
        )
    if args.json:
        document = {"repeats": args.repeats, "seed": SEED, "circular_index": INDEX, "rows": rows}
        args.json.write_text(json.dumps(document, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
