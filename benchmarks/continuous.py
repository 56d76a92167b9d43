"""A horizon-15 continuous refinement on paper-3, against the way a user would write it.

    python benchmarks/continuous.py --json continuous.json [--repeats 3] [--horizon 15]

Every side refines the same start, the best discrete sequence of ``U^15`` (found once by the
engine, untimed), inside the same box, by scipy's L-BFGS-B with the same options
(``maxiter`` 50, ``ftol`` = ``gtol`` = 1e-8), on the same objective, ``trace(P)`` after the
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
reached the same optimum (objective within 1e-6 relative).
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

from activeslam import get_objective, load_scenario
from activeslam.lookahead import LookaheadEngine
from activeslam.planning import PlanningProblem
from activeslam.refine import refine
from activeslam.simulate import initial_belief

SAME_OPTIMUM = 1e-6
"""Relative agreement required of the optima (the sides' gradients differ in rounding)."""
OPTIONS = {"maxiter": 50, "ftol": 1e-8, "gtol": 1e-8}
"""L-BFGS-B's options on every side, the ``continuous`` planner's defaults."""


def scipy_refinement(objective: Callable[[np.ndarray], float], start: np.ndarray, problem: PlanningProblem):
    """``start`` refined by L-BFGS-B with scipy's own finite differences of ``objective``."""
    length = start.shape[0]
    bounds = Bounds(np.tile(problem.lower, length), np.tile(problem.upper, length))
    found = minimize(objective, start.ravel(), method="L-BFGS-B", bounds=bounds, options=OPTIONS)
    return float(found.fun), int(found.nfev)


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
        sides: dict[str, Callable[[], tuple[float, int]]] = {
            "naive": lambda p=problem, t=template: scipy_refinement(
                lambda x: naive_rollout(t, belief, p, x.reshape(-1, 2)), start, p
            ),
            "engine, one rollout per evaluation": lambda p=problem, e=engine: scipy_refinement(
                lambda x: float(e.evaluate_controls(belief, x.reshape(1, -1, 2))[0]), start, p
            ),
            "engine, batched": lambda p=problem, e=engine: (lambda r: (r.objective, r.rollouts))(
                refine(e, belief, start, p.lower, p.upper, iterations=OPTIONS["maxiter"], tolerance=1e-8)
            ),
        }
        times: dict[str, list[float]] = {side: [] for side in sides}
        results: dict[str, tuple[float, int]] = {}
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
                    "same_optimum": abs(results[side][0] - naive_value) <= SAME_OPTIMUM * abs(naive_value),
                }
                for side in sides
            },
            "ratio": medians["naive"] / medians["engine, batched"],
            "ratio_unbatched": medians["naive"] / medians["engine, one rollout per evaluation"],
        }
        rows.append(row)
        print(f"\n{label} (horizon {args.horizon}, {row['free_controls']} free controls)")
        print(f"  {'side':<36} {'median s':>9} {'trace':>12} {'evals':>6}  same optimum")
        for side, numbers in row["sides"].items():
            print(
                f"  {side:<36} {numbers['seconds']:9.4f} {numbers['objective']:12.8g} "
                f"{numbers['evaluations']:6d}  {numbers['same_optimum']}"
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
