"""A horizon-15 continuous refinement on paper-3, against the way a user would write it.

    python benchmarks/continuous.py --json continuous.json [--repeats 3] [--horizon 15]

Every side refines the same start, the best discrete sequence of ``U^15`` (found once by the
engine, untimed), inside the same box, by scipy's L-BFGS-B with the same options
(``ftol`` = ``gtol`` = 1e-8, ``maxiter`` 1000: to convergence), on the same objective, ``trace(P)`` after the
zero-innovation rollout:

- ``naive``: scipy's own finite differences (``2-point``), each evaluation stepping a
  deep-copied filterpy ``ExtendedKalmanFilter`` through the sequence (naive.py);
- ``engine, one rollout per evaluation``: scipy's own finite differences, each evaluation
  one rollout of the look-ahead engine (``evaluate_controls`` of one sequence);
- ``engine, batched`` (what the ``continuous`` planner does, :func:`activeslam.refine.refine`):
  the value and all the forward differences in one batched rollout per evaluation.

The middle row separates the two gains: the engine's faster step, and the batching. Two
boxes: ``paper-3-box`` (speed fixed at U's 1 m/s, turn rate in U's range: 15 free
controls) and a wide box (speed 0.5 to 1.5 m/s, turn rate ±0.6 rad/s: 30). Medians of
``--repeats`` interleaved repetitions; the ratio is naive / batched, with whether both
reached the same optimum (objective within 1e-4 relative, the difference printed).
"""

from __future__ import annotations

import os

# Both sides single-threaded: OpenBLAS threads fighting over a shared 2-core machine make
# filterpy's n × n products erratic, and the engine's kernels use no BLAS.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import statistics
import sys
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
from scipy.optimize import Bounds, minimize

sys.path.insert(0, str(Path(__file__).resolve().parent))

from naive import naive_filter, naive_rollout

from activeslam import Belief, get_objective, load_scenario
from activeslam.lookahead import LookaheadEngine
from activeslam.planning import PlanningProblem
from activeslam.refine import refine
from activeslam.simulate import initial_belief

SAME_OPTIMUM = 1e-4
"""Relative agreement required of the optima. The sides' objectives and gradients differ in
rounding only, but in a flat valley (the wide box) L-BFGS-B's stopping test (``ftol``) then
stops them at points whose objectives differ by about 1e-5 relative, under 0.01 % of what
the refinement gains; each row prints the actual difference."""
OPTIONS = {"maxiter": 1000, "ftol": 1e-8, "gtol": 1e-8}
"""L-BFGS-B's options on every side: the ``continuous`` planner's tolerance, and iterations
enough that every side converges (the planner's default of 50 stops the wide box early,
where the sides' rounding has not yet been washed out)."""


def scipy_refinement(objective: Callable[[np.ndarray], float], start: np.ndarray, problem: PlanningProblem):
    """``start`` refined by L-BFGS-B with scipy's own finite differences of ``objective``."""
    length = start.shape[0]
    bounds = Bounds(np.tile(problem.lower, length), np.tile(problem.upper, length))
    found = minimize(objective, start.ravel(), method="L-BFGS-B", bounds=bounds, options=OPTIONS)
    return float(found.fun), int(found.nfev), int(found.nit)


def batched_refinement(engine: LookaheadEngine, belief: Belief, start: np.ndarray, problem: PlanningProblem):
    """``start`` refined as the ``continuous`` planner refines, with the same options."""
    found = refine(
        engine,
        belief,
        start,
        problem.lower,
        problem.upper,
        iterations=OPTIONS["maxiter"],
        tolerance=OPTIONS["ftol"],
    )
    return found.objective, found.rollouts, found.iterations


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="FILE", help="write the results as JSON")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--horizon", type=int, default=15)
    args = parser.parse_args()
    scenario = load_scenario("paper-3-box")
    belief = initial_belief(scenario, 0)
    trace = get_objective("trace")
    boxes = {
        "paper-3-box": scenario.problem,
        "wide box": PlanningProblem(
            scenario.motion, scenario.sensor, scenario.controls, np.array([0.5, -0.6]), np.array([1.5, 0.6])
        ),
    }
    started = time.perf_counter()
    found = LookaheadEngine(scenario.problem, trace).search(belief, args.horizon)
    search_s = time.perf_counter() - started
    start = scenario.controls[list(found.indices)]
    print(f"start: the best of U^{args.horizon}, trace {found.objective:.6g} ({search_s:.1f} s, untimed)")
    rows = []
    for label, problem in boxes.items():
        engine = LookaheadEngine(problem, trace)
        template = naive_filter(belief)
        sides: dict[str, Callable[[], tuple[float, int, int]]] = {
            "naive": lambda p=problem, t=template: scipy_refinement(
                lambda x: naive_rollout(t, belief, p, x.reshape(-1, 2)), start, p
            ),
            "engine, one rollout per evaluation": lambda p=problem, e=engine: scipy_refinement(
                lambda x: float(e.evaluate_controls(belief, x.reshape(1, -1, 2))[0]), start, p
            ),
            "engine, batched": lambda p=problem, e=engine: batched_refinement(e, belief, start, p),
        }
        times: dict[str, list[float]] = {side: [] for side in sides}
        results: dict[str, tuple[float, int, int]] = {}
        for _ in range(args.repeats):
            for side, run in sides.items():
                began = time.perf_counter()
                results[side] = run()
                times[side].append(time.perf_counter() - began)
        medians = {side: statistics.median(values) for side, values in times.items()}
        naive_value = results["naive"][0]
        row = {
            "box": label,
            "horizon": args.horizon,
            "free_controls": int(
                np.sum(np.tile(problem.lower, args.horizon) < np.tile(problem.upper, args.horizon))
            ),
            "start_objective": found.objective,
            "sides": {
                side: {
                    "seconds": medians[side],
                    "objective": results[side][0],
                    "evaluations": results[side][1],
                    "iterations": results[side][2],
                    "relative_difference": abs(results[side][0] - naive_value) / abs(naive_value),
                    "same_optimum": abs(results[side][0] - naive_value) <= SAME_OPTIMUM * abs(naive_value),
                }
                for side in sides
            },
            "ratio": medians["naive"] / medians["engine, batched"],
            "ratio_unbatched": medians["naive"] / medians["engine, one rollout per evaluation"],
        }
        rows.append(row)
        print(f"\n{label} (horizon {args.horizon}, {row['free_controls']} free controls)")
        print(f"  {'side':<36} {'median s':>9} {'trace':>12} {'evals':>6} {'iters':>5}  vs naive")
        for side, numbers in row["sides"].items():
            print(
                f"  {side:<36} {numbers['seconds']:9.4f} {numbers['objective']:12.8g} "
                f"{numbers['evaluations']:6d} {numbers['iterations']:5d}  "
                f"{numbers['relative_difference']:.1e} ({'same' if numbers['same_optimum'] else 'differs'})"
            )
        print(
            f"  naive / batched = {row['ratio']:.1f}x; "
            f"naive / one rollout per evaluation = {row['ratio_unbatched']:.1f}x"
        )
    if args.json:
        report = {
            "benchmark": "continuous",
            "repeats": args.repeats,
            "search_seconds": search_s,
            "rows": rows,
        }
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
        print(f"written to {args.json}")


if __name__ == "__main__":
    main()
