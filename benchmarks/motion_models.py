"""Per-decision time of the look-ahead engine with the ``odometry`` motion model against ``unicycle``.

    python benchmarks/motion_models.py --json motion-models.json [--repeats R]

Both models go through the same engine path: the model's own vectorised ``step`` and
``jacobians`` give the children's poses and Jacobians, and the compiled kernels do the
covariance algebra for any noise dimension. The two problems share the belief, the
sensor and the tree: each unicycle control ``[v, γ]`` (``dt = 1``) has the odometry
control ``[v cos γ, v sin γ, γ]``, the same motion from any pose, so the same poses and
the same visibility at every node. What differs is the model's Python code and the noise
dimension (3 against 2). Sides interleaved, medians of ``R`` repetitions, their ratio.
"""

from __future__ import annotations

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import statistics
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from lookahead import TRACE, TURN_RATES, map_problem, paper_problem

from activeslam import get_motion_model
from activeslam.lookahead import LookaheadEngine
from activeslam.planning import PlanningProblem

CASES = [("paper-7", 7, 3), ("paper-7", 7, 5), ("map-20", 7, 4), ("map-50", 7, 3)]
"""(problem, controls, horizon)."""


def odometry_twin(problem: PlanningProblem) -> PlanningProblem:
    """The problem with each unicycle control as the pose increment it makes (``dt = 1``)."""
    speed, turn = problem.controls.T
    increments = np.stack([speed * np.cos(turn), speed * np.sin(turn), turn], axis=-1)
    motion = get_motion_model("odometry", noise_std=[0.03, 0.03, 0.02])
    return PlanningProblem(motion, problem.sensor, increments)


def decision_seconds(problem: PlanningProblem, belief, horizon: int) -> tuple[float, tuple[int, ...]]:
    started = time.perf_counter()
    found = LookaheadEngine(problem, TRACE).search(belief, horizon)
    return time.perf_counter() - started, found.indices


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", type=Path, help="write the rows to this file")
    parser.add_argument("--repeats", type=int, default=7)
    args = parser.parse_args()
    rows = []
    for label, controls, horizon in CASES:
        if label.startswith("paper"):
            case = paper_problem(int(label.split("-")[1]), controls)
        else:
            case = map_problem(int(label.split("-")[1]), controls, 9.0)
        assert len(TURN_RATES[controls]) == controls
        unicycle, odometry = case.problem, odometry_twin(case.problem)
        for problem in (unicycle, odometry):  # warm: kernels loaded, caches filled
            decision_seconds(problem, case.belief, horizon)
        times: dict[str, list[float]] = {"unicycle": [], "odometry": []}
        for _ in range(args.repeats):
            for name, problem in (("unicycle", unicycle), ("odometry", odometry)):
                seconds, _ = decision_seconds(problem, case.belief, horizon)
                times[name].append(seconds)
        medians = {name: statistics.median(values) for name, values in times.items()}
        row = {
            "case": case.label,
            "controls": controls,
            "horizon": horizon,
            "unicycle_ms": 1e3 * medians["unicycle"],
            "odometry_ms": 1e3 * medians["odometry"],
            "ratio": medians["odometry"] / medians["unicycle"],
        }
        rows.append(row)
        print(
            f"{row['case']:<22} |U| = {controls}, N = {horizon}: unicycle {row['unicycle_ms']:.3g} ms, "
            f"odometry {row['odometry_ms']:.3g} ms, ratio {row['ratio']:.2f}"
        )
    if args.json:
        args.json.write_text(json.dumps({"repeats": args.repeats, "rows": rows}, indent=2) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
