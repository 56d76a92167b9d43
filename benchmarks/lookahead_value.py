"""The tables of ``docs/lookahead-value.md`` from a store of the built-in sweep ``lookahead-value``.

    activeslam sweep lookahead-value --db lv.sqlite --workers 2
    python benchmarks/lookahead_value.py lv.sqlite [--json lv.json] [--resamples 2000]

Four tables, as Markdown on stdout (``--json`` also writes the numbers):

1. **Predictors.** Spearman's rank correlation of each cheap predictor with greedy's
   relative regret at horizon 3 (``regret / optimal objective``), over the decisions with
   three steps left or more of greedy's own runs (the ``regret_horizon`` grid), per base
   scenario and pooled; 95 % interval from a bootstrap over runs (decisions of one run
   are not independent).
2. **Gain–cost.** On Table I's scenarios (20 seeds): each planner's mean relative gain
   over greedy, ``(greedy − planner) / greedy`` of trace(P_N|N)/M on the same seed, with
   a Student-t interval; the share of hybrid's gain it recovers (bootstrap over seeds);
   its nodes over hybrid's.
3. **Regimes.** Per scenario and length: greedy's regret and how often its first control
   differs from the 3-step optimum's (50 steps), the gain of hybrid and of adaptive
   (``agreement``) over greedy, and nodes per decision.
4. **Table I's orderings.** Per regime, the order of circular, greedy and hybrid in each
   of Table I's four columns, against the paper's.
"""

from __future__ import annotations

import argparse
import json
from collections import defaultdict
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from activeslam.report import mean_ci
from activeslam.runs import RunSummary, planner_label
from activeslam.store import ResultStore

GREEDY, HYBRID, AGREEMENT = "greedy", "hybrid(horizon=3)", 'adaptive(predictor="agreement", threshold=0.5)'
REGIMES = {"": "as in Table I", "-odometry": "odometry 4× noisier", "-ranging": "ranging sensor",
           "-uncertain-start": "uncertain start"}  # fmt: skip
PAPER_ORDER = {("3", 50): "mpc < greedy < circle", ("3", 500): "mpc < greedy < circle",
               ("7", 50): "mpc < circle < greedy", ("7", 500): "mpc < greedy < circle"}  # fmt: skip
"""The order of Table I's three planners (lower is better) in each of its columns."""


def bootstrap(groups: Sequence[Any], statistic: Any, resamples: int, rng: np.random.Generator) -> list[float]:
    """95 % percentile interval of ``statistic(groups)`` over resamples of the groups."""
    values = []
    for _ in range(resamples):
        chosen = rng.integers(0, len(groups), len(groups))
        value = statistic([groups[i] for i in chosen])
        if np.isfinite(value):
            values.append(value)
    return [float(np.quantile(values, 0.025)), float(np.quantile(values, 0.975))] if values else [np.nan] * 2


def spearman(runs: Sequence[list[tuple[float, float]]]) -> float:
    pairs = np.array([p for run in runs for p in run if np.isfinite(p[0])])
    if len(pairs) < 3 or np.ptp(pairs[:, 0]) == 0 or np.ptp(pairs[:, 1]) == 0:
        return float("nan")
    return float(stats.spearmanr(pairs[:, 0], pairs[:, 1]).statistic)


def predictor_table(summaries: list[RunSummary], resamples: int, rng: np.random.Generator) -> list[dict]:
    by_base: dict[str, list[RunSummary]] = defaultdict(list)
    for s in summaries:
        if s.regret:
            by_base[s.spec.scenario[:7]].append(s)
            by_base["pooled"].append(s)
    rows = []
    for base, runs in sorted(by_base.items()):
        names = sorted(runs[0].regret[0]["predictors"])
        for name in names:
            per_run = [
                [
                    (float("nan") if r["predictors"][name] is None else r["predictors"][name],
                     r["regret"] / abs(r["optimal_objective"]))
                    for r in s.regret
                    if r["horizon"] == 3
                ]
                for s in runs
            ]  # fmt: skip
            rows.append(
                {
                    "base": base,
                    "predictor": name,
                    "decisions": sum(len(r) for r in per_run),
                    "spearman": spearman(per_run),
                    "ci95": bootstrap(per_run, spearman, resamples, rng),
                }
            )
    return rows


def final(s: RunSummary) -> float:
    return s.final_trace_per_state


def by_cell(summaries: list[RunSummary]) -> dict[tuple[str, int], dict[str, dict[int, RunSummary]]]:
    cells: dict[tuple[str, int], dict[str, dict[int, RunSummary]]] = defaultdict(lambda: defaultdict(dict))
    for s in summaries:  # a run with regret and one without of one seed are the same run
        runs = cells[s.spec.scenario, s.spec.steps][planner_label(s.spec.planner, s.spec.options)]
        if s.regret or s.spec.seed not in runs:
            runs[s.spec.seed] = s
    return cells


def gain_rows(
    cells: dict, scenarios: Sequence[str], seeds: int, resamples: int, rng: np.random.Generator
) -> list[dict]:
    """Each planner against greedy and hybrid on the first ``seeds`` seeds of each cell, and
    the same pooled over the cells (relative gains, so the cells weigh alike)."""
    rows = []
    pooled: dict[str, list[tuple[float, float, int, int]]] = defaultdict(list)
    for (scenario, steps), planners in sorted(cells.items()):
        if scenario not in scenarios or GREEDY not in planners or HYBRID not in planners:
            continue
        greedy, hybrid = planners[GREEDY], planners[HYBRID]
        for label, runs in sorted(planners.items()):
            if label == GREEDY or not label.startswith(("adaptive", "hybrid")):
                continue
            common = sorted(set(greedy) & set(hybrid) & set(runs))[:seeds]
            samples = [
                ((final(greedy[k]) - final(runs[k])) / final(greedy[k]),
                 (final(greedy[k]) - final(hybrid[k])) / final(greedy[k]),
                 sum(runs[k].nodes), sum(hybrid[k].nodes))
                for k in common
            ]  # fmt: skip
            pooled[label] += samples
            rows.append(
                {
                    "scenario": scenario,
                    "steps": steps,
                    "planner": label,
                    **gain_summary(samples, resamples, rng),
                }
            )
    for label, samples in sorted(pooled.items()):
        rows.append(
            {"scenario": "all four", "steps": 0, "planner": label, **gain_summary(samples, resamples, rng)}
        )
    return rows


def recovered(samples: Sequence[tuple[float, float, int, int]]) -> float:
    hybrid = np.mean([s[1] for s in samples])
    return float(np.mean([s[0] for s in samples]) / hybrid) if hybrid > 0 else float("nan")


def gain_summary(
    samples: list[tuple[float, float, int, int]], resamples: int, rng: np.random.Generator
) -> dict:
    mean, low, high = mean_ci([s[0] for s in samples])
    return {
        "seeds": len(samples),
        "gain": mean,
        "gain_ci95": [low, high],
        "hybrid_gain": float(np.mean([s[1] for s in samples])),
        "recovered": recovered(samples),
        "recovered_ci95": bootstrap(samples, recovered, resamples, rng),
        "nodes_ratio": float(sum(s[2] for s in samples) / sum(s[3] for s in samples)),
    }


def regime_rows(cells: dict) -> list[dict]:
    rows = []
    for (scenario, steps), planners in sorted(cells.items(), key=lambda c: (c[0][0][:7], c[0][1], c[0][0])):
        if "circular(index=2)" not in planners and "circular(index=4)" not in planners:
            continue
        greedy = planners[GREEDY]
        row: dict[str, Any] = {"scenario": scenario, "steps": steps}
        regret = [
            (r["regret"] / abs(r["optimal_objective"]), r["differs"])
            for s in greedy.values()
            for r in (s.regret or [])
            if r["horizon"] == 3
        ]
        row["relative_regret"] = float(np.mean([r for r, _ in regret])) if regret else None
        row["differs"] = float(np.mean([d for _, d in regret])) if regret else None
        for label, key in ((HYBRID, "hybrid"), (AGREEMENT, "adaptive")):
            seeds = sorted(set(greedy) & set(planners[label]))
            gains = [(final(greedy[k]) - final(planners[label][k])) / final(greedy[k]) for k in seeds]
            mean, low, high = mean_ci(gains)
            row[f"{key}_gain"], row[f"{key}_gain_ci95"] = mean, [low, high]
            row[f"{key}_nodes"] = float(np.mean([n for k in seeds for n in planners[label][k].nodes]))
        row["greedy_nodes"] = float(np.mean([n for s in greedy.values() for n in s.nodes]))
        circle = next(planners[c] for c in ("circular(index=2)", "circular(index=4)") if c in planners)
        means = {
            "circle": np.mean([final(s) for s in circle.values()]),
            "greedy": np.mean([final(s) for s in greedy.values()]),
            "mpc": np.mean([final(s) for s in planners[HYBRID].values()]),
        }
        row["means"] = {k: float(v) for k, v in means.items()}
        row["order"] = " < ".join(sorted(means, key=lambda k: means[k]))
        row["paper_order"] = PAPER_ORDER[scenario[6], steps]
        rows.append(row)
    return rows


def pct(value: float | None, digits: int = 1) -> str:
    return "—" if value is None or not np.isfinite(value) else f"{100 * value:.{digits}f} %"


def interval(values: Sequence[float], digits: int = 1) -> str:
    return f"[{pct(values[0], digits)}, {pct(values[1], digits)}]"


def table(header: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    """A Markdown table."""
    return [f"| {' | '.join(row)} |" for row in [header, ["---"] * len(header), *rows]]


def markdown(result: dict) -> str:
    out = [
        "**Predictors** (Spearman's ρ with greedy's relative regret at horizon 3, 95 % bootstrap over runs)",
        "",
    ]
    out += table(
        ["base", "predictor", "decisions", "ρ [95 % CI]"],
        [
            [r["base"], f"`{r['predictor']}`", str(r["decisions"]),
             f"{r['spearman']:+.2f} [{r['ci95'][0]:+.2f}, {r['ci95'][1]:+.2f}]"]
            for r in result["predictors"]
        ],
    )  # fmt: skip
    out += ["", "**Gain–cost** (relative gain over greedy of trace(P_N|N)/M, paired by seed)", ""]
    out += table(
        ["scenario", "steps", "planner", "seeds", "gain [95 % CI]", "hybrid's gain", "recovered [95 % CI]",
         "nodes / hybrid's"],
        [
            [r["scenario"], str(r["steps"] or "50, 500"), f"`{r['planner']}`", str(r["seeds"]),
             f"{pct(r['gain'], 2)} {interval(r['gain_ci95'], 2)}", pct(r["hybrid_gain"], 2),
             f"{pct(r['recovered'], 0)} {interval(r['recovered_ci95'], 0)}", pct(r["nodes_ratio"], 0)]
            for r in result["gain_cost"]
        ],
    )  # fmt: skip
    out += ["", "**Regimes** (10 seeds; regret and differs: greedy at 50 steps, horizon 3)", ""]
    out += table(
        ["scenario", "steps", "greedy's regret", "first control differs", "hybrid's gain [95 % CI]",
         "adaptive's gain [95 % CI]", "nodes/decision greedy · hybrid · adaptive", "order", "paper"],
        [
            [r["scenario"], str(r["steps"]), pct(r["relative_regret"], 2), pct(r["differs"], 0),
             f"{pct(r['hybrid_gain'], 2)} {interval(r['hybrid_gain_ci95'], 2)}",
             f"{pct(r['adaptive_gain'], 2)} {interval(r['adaptive_gain_ci95'], 2)}",
             f"{r['greedy_nodes']:.3g} · {r['hybrid_nodes']:.3g} · {r['adaptive_nodes']:.3g}",
             r["order"], r["paper_order"]]
            for r in result["regimes"]
        ],
    )  # fmt: skip
    return "\n".join(out)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("db", help="a store of the lookahead-value sweep")
    parser.add_argument("--json", metavar="FILE", help="also write the numbers as JSON")
    parser.add_argument("--resamples", type=int, default=2000, help="bootstrap resamples (default 2000)")
    parser.add_argument("--seed", type=int, default=0, help="seed of the bootstrap (default 0)")
    args = parser.parse_args()
    with ResultStore(args.db, read_only=True) as store:
        summaries = [o for o in store.outcomes() if isinstance(o, RunSummary)]
    rng = np.random.default_rng(args.seed)
    cells = by_cell(summaries)
    result = {
        "runs": len(summaries),
        "predictors": predictor_table(summaries, args.resamples, rng),
        "gain_cost": gain_rows(cells, ["paper-3", "paper-7"], 20, args.resamples, rng),
        "regimes": regime_rows(cells),
    }
    print(markdown(result))
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=1), encoding="utf-8")


if __name__ == "__main__":
    main()
