"""The tables of ``docs/exploration.md`` from a store of the built-in sweep ``exploration``.

    activeslam sweep exploration --db exploration.sqlite --workers 2
    python benchmarks/exploration_tables.py exploration.sqlite [--json exploration.json]

Three tables, as Markdown on stdout (``--json`` also writes the numbers):

1. **Per world and planner**, means over the seeds with 95 % Student-t intervals: landmarks
   mapped at the end, the mapped fraction at steps 100 and 250 (where the store has the
   per-step counts), ``world_uncertainty``, Table I's ``trace(P)/M``, map RMSE, robot
   RMSE, the landmarks' NEES over its degrees of freedom ``2·mapped`` (1 for a consistent
   filter) and the share of runs whose NEES lies inside the two-sided 95 % χ² interval,
   path length, the median time and nodes of a decision.
2. **Paired against hybrid** on common seeds: the mean difference of ``world_uncertainty``
   and of landmarks mapped, with 95 % intervals, and how often the planner wins a seed.
3. **The issue's test**, per world: whether ``explore`` maps at least as many landmarks
   on average as each planner that plans under Assumption II (``greedy``, ``hybrid``),
   whether its mean ``world_uncertainty`` is the lowest of the look-ahead planners, and
   whether the paired interval of its difference to ``hybrid`` excludes 0.
"""

from __future__ import annotations

import argparse
import json
import math
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from activeslam.report import mean_ci, paired
from activeslam.runs import RunSummary, planner_label
from activeslam.store import ResultStore

HYBRID, EXPLORE = "hybrid(horizon=3)", "explore(horizon=3)"
ASSUMPTION_II = ("greedy", HYBRID)
"""The planners that predict under the paper's Assumption II (no new landmark)."""
LOOKAHEAD = ("greedy", HYBRID, EXPLORE)
SNAPSHOTS = (100, 250)
"""Steps at which table 1 gives the mapped fraction."""


def label(summary: RunSummary) -> str:
    return planner_label(summary.spec.planner, summary.spec.options)


def interval(values: Sequence[float], spec: str = ".4g") -> tuple[str, list[float]]:
    """``mean [low, high]`` as text, and the three numbers."""
    finite = [v for v in values if v is not None and math.isfinite(v)]
    if not finite:
        return "—", [math.nan] * 3
    mean, low, high = mean_ci(finite)
    text = f"{mean:{spec}}" if math.isnan(low) else f"{mean:{spec}} [{low:{spec}}, {high:{spec}}]"
    return text, [mean, low, high]


def nees_consistency(summaries: Sequence[RunSummary]) -> tuple[float, float]:
    """Mean NEES per degree of freedom, and the share of runs inside the 95 % χ² interval."""
    ratios, inside = [], []
    for s in summaries:
        if s.landmark_nees is None or not s.mapped:
            continue
        dof = 2 * s.mapped
        ratios.append(s.landmark_nees / dof)
        low, high = stats.chi2.ppf([0.025, 0.975], dof)
        inside.append(low <= s.landmark_nees <= high)
    return (float(np.mean(ratios)), float(np.mean(inside))) if ratios else (math.nan, math.nan)


def fraction_at(summary: RunSummary, step: int) -> float:
    counts = getattr(summary, "mapped_per_step", None) or []
    if step >= len(counts) or not summary.landmarks:
        return math.nan
    return counts[step] / summary.landmarks


def world_table(groups: dict[tuple[str, str], list[RunSummary]]) -> list[dict[str, Any]]:
    rows = []
    for (world, planner), runs in groups.items():
        mean_nees, inside = nees_consistency(runs)
        row: dict[str, Any] = {"world": world, "planner": planner, "runs": len(runs)}
        for name in ("mapped", "final_world_uncertainty", "final_trace_per_state", "map_rmse", "robot_rmse",
                     "path_length"):  # fmt: skip
            row[name] = interval([getattr(s, name) for s in runs])
        for step in SNAPSHOTS:
            row[f"fraction_at_{step}"] = interval([fraction_at(s, step) for s in runs], ".2f")
        row["landmarks"] = runs[0].landmarks
        row["nees_per_dof"], row["nees_inside_95"] = mean_nees, inside
        row["decision_ms"] = 1e3 * float(np.median([s.median_decision_seconds for s in runs]))
        row["nodes_per_decision"] = float(np.mean([np.mean(s.nodes) if s.nodes else 0.0 for s in runs]))
        rows.append(row)
    return rows


def paired_table(groups: dict[tuple[str, str], list[RunSummary]]) -> list[dict[str, Any]]:
    rows = []
    worlds = sorted({world for world, _ in groups})
    for world in worlds:
        baseline = {s.spec.seed: s for s in groups.get((world, HYBRID), [])}
        for (other_world, planner), runs in groups.items():
            if other_world != world or planner == HYBRID:
                continue
            common = [s for s in runs if s.spec.seed in baseline]
            if len(common) < 2:
                continue
            row: dict[str, Any] = {"world": world, "planner": planner, "seeds": len(common)}
            for name in ("final_world_uncertainty", "mapped"):
                row[name] = paired(
                    planner,
                    [float(getattr(s, name)) for s in common],
                    [float(getattr(baseline[s.spec.seed], name)) for s in common],
                )
            rows.append(row)
    return rows


def verdicts(world_rows: list[dict[str, Any]], paired_rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    out = []
    for world in sorted({r["world"] for r in world_rows}):
        means = {r["planner"]: r for r in world_rows if r["world"] == world}
        if EXPLORE not in means:
            continue
        mapped = {p: means[p]["mapped"][1][0] for p in means}
        uncertainty = {p: means[p]["final_world_uncertainty"][1][0] for p in LOOKAHEAD if p in means}
        versus = next((r for r in paired_rows if r["world"] == world and r["planner"] == EXPLORE), None)
        if versus is None:  # fewer than two seeds in common with hybrid
            continue
        low, high = versus["final_world_uncertainty"]["ci95"]
        out.append(
            {
                "world": world,
                "maps_at_least_as_many": all(
                    mapped[EXPLORE] >= mapped[p] for p in ASSUMPTION_II if p in mapped
                ),
                "mapped": mapped,
                "lowest_world_uncertainty": min(uncertainty, key=uncertainty.__getitem__) == EXPLORE,
                "interval_excludes_zero": high < 0 or low > 0,
                "difference_to_hybrid": [versus["final_world_uncertainty"]["mean_difference"], low, high],
            }
        )
    return out


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("db", type=Path, help="a store of the exploration sweep")
    parser.add_argument("--json", type=Path, help="also write the numbers to this file")
    args = parser.parse_args()
    with ResultStore(args.db, create=False, read_only=True) as store:
        summaries = [o for o in store.outcomes() if isinstance(o, RunSummary)]
    groups: dict[tuple[str, str], list[RunSummary]] = defaultdict(list)
    for s in sorted(summaries, key=lambda s: (s.spec.scenario, label(s), s.spec.seed)):
        groups[(s.spec.scenario, label(s))].append(s)
    world_rows, paired_rows = world_table(groups), paired_table(groups)
    checks = verdicts(world_rows, paired_rows)

    print("| world | planner | runs | mapped | at 100 | at 250 | world_uncertainty | trace(P)/M "
          "| map RMSE [m] | robot RMSE [m] | NEES / dof | NEES in 95 % | path [m] | decision "
          "| nodes |")  # fmt: skip
    print("|" + " --- |" * 15)
    for r in world_rows:
        cells = [r["world"], f"`{r['planner']}`", str(r["runs"]), f"{r['mapped'][0]} / {r['landmarks']}",
                 r["fraction_at_100"][0], r["fraction_at_250"][0], r["final_world_uncertainty"][0],
                 r["final_trace_per_state"][0],
                 r["map_rmse"][0], r["robot_rmse"][0], f"{r['nees_per_dof']:.3g}",
                 f"{100 * r['nees_inside_95']:.0f} %", r["path_length"][0], f"{r['decision_ms']:.3g} ms",
                 f"{r['nodes_per_decision']:.4g}"]  # fmt: skip
        print("| " + " | ".join(cells) + " |")
    print()
    print("| world | planner | seeds | world_uncertainty − hybrid's [95 % CI] | wins "
          "| mapped − hybrid's [95 % CI] |")  # fmt: skip
    print("|" + " --- |" * 6)
    for r in paired_rows:
        u, m = r["final_world_uncertainty"], r["mapped"]
        cells = [r["world"], f"`{r['planner']}`", str(r["seeds"]),
                 f"{u['mean_difference']:+.4g} [{u['ci95'][0]:+.4g}, {u['ci95'][1]:+.4g}]",
                 f"{100 * u['win_rate']:.0f} %",
                 f"{m['mean_difference']:+.3g} [{m['ci95'][0]:+.3g}, {m['ci95'][1]:+.3g}]"]  # fmt: skip
        print("| " + " | ".join(cells) + " |")
    print()
    print("| world | explore maps ≥ greedy, hybrid "
          "| lowest mean world_uncertainty of the look-ahead planners "
          "| paired interval vs hybrid excludes 0 |")  # fmt: skip
    print("|" + " --- |" * 4)
    for c in checks:
        diff = c["difference_to_hybrid"]
        excludes = "yes" if c["interval_excludes_zero"] else "no"
        cells = [c["world"], "yes" if c["maps_at_least_as_many"] else "no",
                 "yes" if c["lowest_world_uncertainty"] else "no",
                 f"{excludes} ({diff[0]:+.4g} [{diff[1]:+.4g}, {diff[2]:+.4g}])"]  # fmt: skip
        print("| " + " | ".join(cells) + " |")
    if args.json:
        document = {"worlds": world_rows, "paired": paired_rows, "checks": checks}
        args.json.write_text(json.dumps(document, indent=2, default=float) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
