"""Per-decision time of ``explore`` against ``hybrid`` on the same beliefs, on the benchmark worlds.

    python benchmarks/exploration.py --json exploration.json [--repeats R] [--every K] [--steps N]

One closed-loop run of ``explore`` (N0 = 3, its defaults) per world, seed 0. At every
``K``-th decision, the belief the run is at is planned for by a copy of the run's own
``explore`` (with its record of the ground seen so far, so the copy decides as the run did)
and by ``hybrid`` (N0 = 3), interleaved ``R`` times; each side's median is its time at that
decision (each side first in turn). The rows give, over the decisions where ``explore``
searched (not those that headed for the frontier, a step of steering and no search), the
ratio of the summed medians, the median and the largest per-decision ratio; and what
``explore`` adds: the virtual landmarks that joined its searches (on average and at most)
beside the real ones, and the share of decisions that headed for the frontier. Beside
them, the same search over *every* unseen grid point (what ``explore`` would cost without
leaving out the points no node of its tree sees), timed once per repetition, as a
multiple of hybrid's time: the cost of the state size that pruning avoids.

``--cold``: also the first decision of a fresh process of each planner on each world's
initial belief, in subprocesses taking turns (the kernels are compiled at install, so this
measures the import and the first call).
"""

from __future__ import annotations

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import copy
import json
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

from activeslam import get_planner, load_scenario, simulate
from activeslam.geometry import with_virtual_landmarks
from activeslam.lookahead import LookaheadEngine
from activeslam.planning import Planner
from activeslam.simulate import initial_belief

WORLDS = ("world-35", "random-20m", "grid-100")
HORIZON = 3
GOAL = 5.0
"""Issue 12's bound on explore's decision time, as a multiple of hybrid's on world-35."""


class Recorder:
    """``explore`` that, at every ``every``-th decision, first times itself (a copy) and
    ``hybrid`` on the belief it is given, then decides as usual."""

    def __init__(self, explore: Any, hybrid: Planner, every: int, repeats: int) -> None:
        self.name = "explore"
        self.explore, self.hybrid, self.every, self.repeats = explore, hybrid, every, repeats
        self.decision = 0
        self.rows: list[dict[str, Any]] = []

    def __deepcopy__(self, memo: dict[int, Any]) -> Recorder:
        """A copy that shares ``rows`` (``simulate`` runs a private copy of its planner)."""
        twin = Recorder(copy.deepcopy(self.explore, memo), self.hybrid, self.every, self.repeats)
        twin.rows = self.rows
        return twin

    def plan(self, belief, steps_left, problem):  # type: ignore[no-untyped-def]
        if self.decision % self.every == 0:
            times: dict[str, list[float]] = {"explore": [], "hybrid": [], "unpruned": []}
            engine = LookaheadEngine(problem, self.explore.objective)
            for repeat in range(self.repeats):
                for name in ("explore", "hybrid")[:: 1 if repeat % 2 else -1]:  # each first in turn
                    # a copy that keeps the record of the ground seen, which belongs to the problem
                    twin = copy.deepcopy(self.explore, {id(problem): problem})
                    planner = twin if name == "explore" else self.hybrid
                    started = time.perf_counter()
                    result = planner.plan(belief, steps_left, problem)
                    times[name].append(time.perf_counter() - started)
                    if name == "explore":
                        details, seen_by = dict(result.details), planner
                # the same search over every unseen point: what leaving out those out of view saves
                unseen = seen_by.virtual_landmarks(belief, seen_by.run_for(problem))
                everything = with_virtual_landmarks(belief, unseen, seen_by.prior_for(problem))
                started = time.perf_counter()
                engine.search(everything, seen_by.horizon_for(steps_left))
                times["unpruned"].append(time.perf_counter() - started)
            self.rows.append(
                {
                    "k": self.decision,
                    "landmarks": belief.num_landmarks,
                    "virtual_landmarks": details["virtual_landmarks"],
                    "unseen_points": len(unseen),
                    "frontier": details["frontier"],
                    **{f"{name}_s": statistics.median(values) for name, values in times.items()},
                }
            )
        self.decision += 1
        return self.explore.plan(belief, steps_left, problem)


def world_row(world: str, every: int, repeats: int, steps: int | None) -> dict[str, Any]:
    scenario = load_scenario(world)
    recorder = Recorder(
        get_planner("explore", horizon=HORIZON), get_planner("hybrid", horizon=HORIZON), every, repeats
    )
    run = simulate(scenario, recorder, steps=steps, seed=0)  # type: ignore[arg-type]
    decisions = recorder.rows
    searched = [d for d in decisions if not d["frontier"]]
    ratios = [d["explore_s"] / d["hybrid_s"] for d in searched]
    return {
        "world": world,
        "steps": len(run.controls),
        "decisions_timed": len(decisions),
        "mapped": run.mapped,
        "landmarks": run.num_landmarks,
        "explore_ms_per_decision": 1e3 * statistics.mean(d["explore_s"] for d in decisions),
        "hybrid_ms_per_decision": 1e3 * statistics.mean(d["hybrid_s"] for d in decisions),
        "ratio_of_sums": sum(d["explore_s"] for d in searched) / sum(d["hybrid_s"] for d in searched),
        "unpruned_ratio_of_sums": sum(d["unpruned_s"] for d in searched)
        / sum(d["hybrid_s"] for d in searched),
        "mean_unseen_points": statistics.mean(d["unseen_points"] for d in decisions),
        "median_ratio": statistics.median(ratios),
        "max_ratio": max(ratios),
        "mean_real_landmarks": statistics.mean(d["landmarks"] for d in decisions),
        "mean_virtual_landmarks": statistics.mean(d["virtual_landmarks"] for d in searched)
        if searched
        else 0.0,
        "max_virtual_landmarks": max((d["virtual_landmarks"] for d in searched), default=0),
        "frontier_share": 1 - len(searched) / len(decisions),
    }


COLD = """
import time
started = time.perf_counter()
from activeslam import get_planner, load_scenario
from activeslam.simulate import initial_belief
from activeslam.geometry import with_virtual_landmarks
scenario = load_scenario({world!r})
belief = initial_belief(scenario, 0)
planner = get_planner({planner!r}, horizon={horizon})
ready = time.perf_counter()
planner.plan(belief, scenario.steps, scenario.problem)
print(time.perf_counter() - ready, ready - started)
"""


def cold_row(world: str, repeats: int) -> dict[str, Any]:
    times: dict[str, list[float]] = {"explore": [], "hybrid": []}
    for _ in range(repeats):
        for planner in times:
            code = COLD.format(world=world, planner=planner, horizon=HORIZON)
            out = subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, check=True
            ).stdout
            times[planner].append(float(out.split()[0]))
    medians = {name: statistics.median(values) for name, values in times.items()}
    return {
        "world": world,
        "explore_first_ms": 1e3 * medians["explore"],
        "hybrid_first_ms": 1e3 * medians["hybrid"],
        "ratio": medians["explore"] / medians["hybrid"],
    }


def positive(text: str) -> int:
    """A command-line integer of at least 1."""
    value = int(text)
    if value < 1:
        raise argparse.ArgumentTypeError(f"must be at least 1, got {value}")
    return value


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the rows to this file")
    parser.add_argument("--repeats", type=positive, default=5)
    parser.add_argument("--every", type=positive, default=10, help="time every K-th decision")
    parser.add_argument("--steps", type=positive, help="run length (default: each world's 500)")
    parser.add_argument("--cold", action="store_true", help="also time each planner's first decision cold")
    args = parser.parse_args()
    initial_belief(load_scenario(WORLDS[0]), 0)  # warm the imports before the first timing
    rows = []
    for world in WORLDS:
        row = world_row(world, args.every, args.repeats, args.steps)
        rows.append(row)
        print(
            f"{world:<11} explore {row['explore_ms_per_decision']:.3g} ms, "
            f"hybrid {row['hybrid_ms_per_decision']:.3g} ms per decision: "
            f"ratio {row['ratio_of_sums']:.2f} (median {row['median_ratio']:.2f}, "
            f"max {row['max_ratio']:.2f}) over {row['decisions_timed']} beliefs; "
            f"{row['mean_virtual_landmarks']:.1f} virtual landmarks on average (at most "
            f"{row['max_virtual_landmarks']}) beside {row['mean_real_landmarks']:.1f} real; "
            f"{100 * row['frontier_share']:.0f} % frontier decisions; "
            f"mapped {row['mapped']}/{row['landmarks']}; a search over all "
            f"{row['mean_unseen_points']:.0f} unseen points on average: "
            f"{row['unpruned_ratio_of_sums']:.1f}× hybrid's time"
        )
    cold = [cold_row(world, args.repeats) for world in WORLDS] if args.cold else []
    for row in cold:
        print(
            f"{row['world']:<11} first decision of a fresh process: "
            f"explore {row['explore_first_ms']:.3g} ms, "
            f"hybrid {row['hybrid_first_ms']:.3g} ms, ratio {row['ratio']:.2f}"
        )
    world35 = rows[0]["ratio_of_sums"]
    print(
        f"world-35: explore / hybrid = {world35:.2f} (goal at most {GOAL:g}): "
        f"{'met' if world35 <= GOAL else 'NOT met'}"
    )
    if args.json:
        document = {"repeats": args.repeats, "every": args.every, "goal": GOAL, "rows": rows, "cold": cold}
        args.json.write_text(json.dumps(document, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
