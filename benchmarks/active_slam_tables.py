"""The tables of docs/exploration.md's "The whole study", from a store of the ``active-slam`` sweep.

    activeslam sweep active-slam --db active-slam.sqlite --workers 2
    python benchmarks/active_slam_tables.py active-slam.sqlite \
        [--json docs/benchmarks/active_slam_tables.json]

For each world and filter update: each planner's mean ``world_error`` [m²] and mean share of
the world mapped; ``active``'s paired differences against ``lawnmower`` and ``explore``
(Student's t 95 % intervals over the common seeds, :func:`activeslam.report.paired`); and,
for the three planners that map the worlds, mean ``world_error``, ``world_uncertainty`` and
the landmarks' NEES per degree of freedom (``landmark_nees / (2 · mapped)``) side by side.
The ``activeslam report`` of the store gives the same means and the differences against its
baseline; this adds the second baseline and the filter's own account beside the truth.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from activeslam.errors import ActiveSlamError
from activeslam.report import mapped_percent, paired
from activeslam.runs import RunSummary, planner_label
from activeslam.store import ResultStore

WORLDS = ("world-35", "random-20m", "grid-100", "em-40")
"""The sweep's worlds, in the page's order."""
FILTERS = ("standard", "invariant")
"""The sweep's filter updates; the invariant runs' scenario is named ``world [invariant]``."""
PLANNERS = ("greedy", "hybrid(horizon=3)", "lawnmower", "explore(horizon=3)", "active")
"""The sweep's planners, as reports label them."""
MAPPING = ("lawnmower", "explore(horizon=3)", "active")
"""The planners that map the worlds, whose filter's account is set beside the truth."""
BASELINES = ("lawnmower", "explore(horizon=3)")
"""What ``active`` is paired against."""


def scenario_name(world: str, update: str) -> str:
    """The scenario name the sweep gives ``world`` under filter ``update``."""
    return world if update == "standard" else f"{world} [{update}]"


def by_group(summaries: list[RunSummary]) -> dict[tuple[str, str], dict[int, RunSummary]]:
    """The runs by (scenario, planner label), then by seed."""
    groups: dict[tuple[str, str], dict[int, RunSummary]] = defaultdict(dict)
    for s in summaries:
        groups[(s.spec.scenario, planner_label(s.spec.planner, s.spec.options))][s.spec.seed] = s
    return groups


def measured(s: RunSummary, name: str) -> float:
    """The run's stored ``name`` (a whole-world metric), or a one-line exit where the run
    was stored before it was kept."""
    value = getattr(s, name)
    if value is None:
        raise SystemExit(
            f"a run of {s.spec.scenario} (seed {s.spec.seed}) has no {name}: stored before it was kept"
        )
    return float(value)


def nees_per_dof(s: RunSummary) -> float:
    """The landmarks' NEES per degree of freedom, NaN with no landmark mapped."""
    mapped = measured(s, "mapped")
    return measured(s, "landmark_nees") / (2 * mapped) if mapped else math.nan


def tables(summaries: list[RunSummary]) -> dict[str, Any]:
    """Every number of the page's tables, by world and filter update."""
    groups = by_group(summaries)
    out: dict[str, Any] = {}
    for world in WORLDS:
        for update in FILTERS:
            scenario = scenario_name(world, update)
            if not all((scenario, p) in groups for p in PLANNERS):
                raise SystemExit(f"the store does not hold every planner's runs of {scenario}")
            row: dict[str, Any] = {"planners": {}, "active_minus": {}}
            for p in PLANNERS:
                runs = list(groups[(scenario, p)].values())
                row["planners"][p] = {
                    "runs": len(runs),
                    "world_error": float(np.mean([measured(r, "world_error") for r in runs])),
                    "world_uncertainty": float(
                        np.mean([measured(r, "final_world_uncertainty") for r in runs])
                    ),
                    "mapped_fraction": float(
                        np.mean([measured(r, "mapped") / measured(r, "landmarks") for r in runs])
                    ),
                    "landmark_nees_per_dof": float(np.nanmean([nees_per_dof(r) for r in runs])),
                }
            active = groups[(scenario, "active")]
            for baseline in BASELINES:
                other = groups[(scenario, baseline)]
                seeds = sorted(set(active) & set(other))
                result = paired(
                    baseline,
                    [measured(active[s], "world_error") for s in seeds],
                    [measured(other[s], "world_error") for s in seeds],
                )
                row["active_minus"][baseline] = {
                    "seeds": len(seeds),
                    "mean_difference": result["mean_difference"],
                    "ci95": result["ci95"],
                }
            out[scenario] = row
    return out


def number(value: float) -> str:
    """Three significant figures, or whole numbers (thin-spaced thousands) from 100 up."""
    return f"{value:.3g}" if abs(value) < 100 else f"{value:,.0f}".replace(",", " ")


def signed(value: float) -> str:
    """:func:`number` with its sign, a true minus."""
    return ("+" if value >= 0 else "−") + number(abs(value))


def markdown(data: dict[str, Any]) -> str:
    """The two tables as the page shows them."""
    lines = [
        "| world | filter | "
        + " | ".join(f"`{p.split('(')[0]}`" for p in PLANNERS)
        + " | `active` − `lawnmower` | `active` − `explore` |",
        "| --- | --- |" + " --- |" * (len(PLANNERS) + 2),
    ]
    for world in WORLDS:
        for update in FILTERS:
            row = data[scenario_name(world, update)]
            planners = row["planners"]
            cells = [
                f"{number(planners[p]['world_error'])} ({mapped_percent(planners[p]['mapped_fraction'])})"
                for p in PLANNERS
            ]
            for baseline in BASELINES:
                diff = row["active_minus"][baseline]
                low, high = diff["ci95"]
                cells.append(
                    "0, run for run"
                    if low == high == diff["mean_difference"] == 0
                    else f"{signed(diff['mean_difference'])} [{signed(low)}, {signed(high)}]"
                )
            lines.append(f"| `{world}` | {update} | " + " | ".join(cells) + " |")
    lines += [
        "",
        "| world | filter | " + " | ".join(f"`{p.split('(')[0]}`" for p in MAPPING) + " |",
        "| --- | --- |" + " --- |" * len(MAPPING),
    ]
    for world in WORLDS:
        for update in FILTERS:
            planners = data[scenario_name(world, update)]["planners"]
            cells = [
                f"{number(planners[p]['world_error'])} / {number(planners[p]['world_uncertainty'])}"
                f" / {planners[p]['landmark_nees_per_dof']:.3g}"
                for p in MAPPING
            ]
            lines.append(f"| `{world}` | {update} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("store", type=Path, help="a store of the active-slam sweep")
    parser.add_argument("--json", type=Path, help="also write the numbers here")
    args = parser.parse_args(argv)
    if not args.store.is_file():
        parser.error(f"no store at {args.store}")
    try:
        with ResultStore(args.store) as store:
            summaries = [o for o in store.outcomes() if isinstance(o, RunSummary)]
    except ActiveSlamError as error:
        parser.error(str(error))
    data = tables(summaries)
    print(markdown(data))
    if args.json is not None:
        args.json.write_text(json.dumps(data, indent=1) + "\n", encoding="utf-8")
    return 0


if __name__ == "__main__":
    sys.exit(main())
