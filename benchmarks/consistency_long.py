"""The landmarks' NEES on long runs, with the standard EKF and with the invariant one.

    python benchmarks/consistency_long.py --json docs/benchmarks/consistency-long.json \
        [--scenario world-35] [--steps 500] [--seeds 20] [--planners greedy,lawnmower,...] [--workers W]

For each planner and each filter (``[filter] update`` = ``standard``, the default EKF, and
``invariant``, the iterated invariant EKF) it runs the same seeds (common random numbers)
as one sweep, with the sweep file's ``filter_update`` key, and prints one row: the share
of runs whose landmark NEES (:func:`activeslam.metrics.landmark_nees`, χ² with ``2·mapped``
degrees of freedom for a consistent filter) lies inside its two-sided 95 % interval, the
mean NEES per degree of freedom, and the means of the map RMSE and the robot RMSE [m]. The consistency bar it
checks (``meets_bar``): at least 80 % of the runs inside and a mean NEES/dof of at most 2.
Rows of planners not run this time are kept from an existing ``--json`` file (same
scenario, steps and seeds), so planners can be measured one at a time.
"""

from __future__ import annotations

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import math
import statistics
import time
from collections import defaultdict
from pathlib import Path
from typing import Any

from scipy import stats

from activeslam.executors import run_all
from activeslam.runs import RunSummary, planner_label
from activeslam.sweepfile import sweep_from_tables

PLANNERS: dict[str, dict[str, Any]] = {
    "greedy": {"name": "greedy"},
    "hybrid(horizon=3)": {"name": "hybrid", "options": {"horizon": 3}},
    "lawnmower": {"name": "lawnmower"},
    "explore(horizon=3)": {"name": "explore", "options": {"horizon": 3}},
    "active": {"name": "active"},
}
FILTERS = ("standard", "invariant")
INSIDE_BAR = 0.8
"""The least share of runs whose NEES lies inside its 95 % interval."""
NEES_PER_DOF_BAR = 2.0
"""The largest mean NEES per degree of freedom."""


def consistency_row(summaries: list[RunSummary]) -> dict[str, Any]:
    """Share inside the 95 % interval, mean NEES/dof, mean map and robot RMSE of some runs."""
    inside, ratios = [], []
    for s in summaries:
        dof = 2 * (s.mapped or 0)
        if s.landmark_nees is None or dof == 0:
            inside.append(False)  # no NEES (nothing mapped or a singular map) counts as outside
            continue
        low, high = stats.chi2.ppf([0.025, 0.975], dof)
        inside.append(bool(low <= s.landmark_nees <= high))
        ratios.append(s.landmark_nees / dof)

    def mean(values: list[float | None]) -> float:
        finite = [v for v in values if v is not None and math.isfinite(v)]
        return statistics.fmean(finite) if finite else math.nan

    fraction = sum(inside) / len(inside)
    nees_per_dof = mean(list(ratios))
    return {
        "runs": len(summaries),
        "fraction_inside_95": fraction,
        "mean_nees_per_dof": nees_per_dof,
        "median_nees_per_dof": statistics.median(ratios) if ratios else math.nan,
        "map_rmse": mean([s.map_rmse for s in summaries]),
        "robot_rmse": mean([s.robot_rmse for s in summaries]),
        "mapped": mean([s.mapped for s in summaries]),
        "meets_bar": fraction >= INSIDE_BAR and nees_per_dof <= NEES_PER_DOF_BAR,
        "nees_per_dof_by_seed": [
            None if s.landmark_nees is None or not s.mapped else s.landmark_nees / (2 * s.mapped)
            for s in summaries
        ],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--scenario", default="world-35")
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--planners", default=",".join(PLANNERS), help="comma-separated labels of PLANNERS")
    parser.add_argument("--filters", default=",".join(FILTERS), help="comma-separated [filter] update values")
    parser.add_argument("--workers", type=int, default=1)
    parser.add_argument("--json", type=Path, default=None, help="write the table and the setup here")
    args = parser.parse_args()
    chosen = args.planners.split(",")
    unknown = sorted(set(chosen) - set(PLANNERS))
    if unknown:
        parser.error(f"unknown planners {unknown}; known: {', '.join(PLANNERS)}")
    filters = args.filters.split(",")
    tables = {
        "name": "consistency-long",
        "scenarios": [args.scenario],
        "planners": [PLANNERS[p] for p in chosen],
        "steps": [args.steps],
        "seeds": args.seeds,
        "filter_update": filters,
    }
    sweep = sweep_from_tables(tables, source="benchmarks/consistency_long.py")
    started = time.perf_counter()
    summaries = run_all(sweep.runs, workers=args.workers)
    seconds = time.perf_counter() - started
    groups: dict[tuple[str, str], list[RunSummary]] = defaultdict(list)
    for s in summaries:
        update = json.loads(s.spec.tables).get("filter", {}).get("update", "standard")
        groups[planner_label(s.spec.planner, s.spec.options), update].append(s)
    rows = []
    print(f"{args.scenario}, {args.steps} steps, seeds 0-{args.seeds - 1} ({seconds:.0f} s)")
    print(
        "| planner | update | runs inside 95 % | mean NEES/dof | median NEES/dof | map RMSE [m] "
        "| robot RMSE [m] | mapped | meets the bar |"
    )
    print("| --- | --- | --- | --- | --- | --- | --- | --- | --- |")
    for planner in chosen:
        for update in filters:
            row = {"planner": planner, "update": update, **consistency_row(groups[planner, update])}
            rows.append(row)
            print(
                f"| {planner} | {update} | {100 * row['fraction_inside_95']:.0f} % "
                f"| {row['mean_nees_per_dof']:.3g} | {row['median_nees_per_dof']:.3g} "
                f"| {row['map_rmse']:.3g} "
                f"| {row['robot_rmse']:.3g} | {row['mapped']:.1f} | {'yes' if row['meets_bar'] else 'no'} |"
            )
    if args.json:
        setup = {"scenario": args.scenario, "steps": args.steps, "seeds": args.seeds}
        seconds_by_planner = {",".join(chosen): seconds}  # the planners run together, and their time
        if args.json.exists():
            earlier = json.loads(args.json.read_text())
            if {k: earlier["setup"].get(k) for k in setup} == setup:
                kept = [row for row in earlier["rows"] if row["planner"] not in chosen]
                rows = sorted(kept + rows, key=lambda row: list(PLANNERS).index(row["planner"]))
                run_before = ",".join(dict.fromkeys(row["planner"] for row in kept))
                earlier_seconds = {run_before: earlier["setup"].get("seconds")}
                before = earlier["setup"].get("seconds_by_planner", earlier_seconds)
                seconds_by_planner = before | seconds_by_planner
        setup["seconds_by_planner"] = seconds_by_planner
        bar = {"fraction_inside_95": INSIDE_BAR, "mean_nees_per_dof": NEES_PER_DOF_BAR}
        args.json.write_text(json.dumps({"setup": setup, "bar": bar, "rows": rows}, indent=2) + "\n")


if __name__ == "__main__":
    main()
