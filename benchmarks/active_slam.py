"""Active SLAM against the exploration baselines: world_error, mapping and cost per decision.

    python benchmarks/active_slam.py [--worlds world-35 ...] [--planners active lawnmower explore]
        [--planners active:whole_cells=true lawnmower ...]
        [--seeds 20] [--steps 500] [--workers 2] [--out docs/benchmarks/active_slam.json]

Each (world, planner, seed) runs in closed loop for ``--steps`` steps (``em-40`` ends at its
400 m travel budget first); the final belief is scored against the truth
(:func:`activeslam.metrics.world_error`), with the mapped fraction, ``world_uncertainty``
and the landmarks' NEES/dof; beside them, each world's ``anchor_floor``
(:func:`activeslam.metrics.anchor_floor`), under which no consistent filter's mean
``world_error`` can be, whatever it plans. For every planner other than the first, the paired
difference ``first − other`` of ``world_error`` over the seeds is given with its 95 %
interval (Student's t; common random numbers make the pairs). The cost of a decision is
timed on the beliefs of one closed-loop run of the first planner (seed 0), CPU time per
decision: its own, and ``hybrid`` (``N0 = 3``)'s on the same beliefs, medians and their ratio.

``--filter-update invariant`` runs every run with that ``[filter] update``
(docs/consistency.md); the journal keeps each run's, and a summary takes one.

Each run is appended to ``--journal`` (JSON lines) as it ends, seed by seed over the
worlds and planners, and runs already there are not made again: a comparison stopped part
way resumes, and ``--no-runs`` summarises what the journal holds (paired over the seeds
that every planner of a world has).
"""

from __future__ import annotations

import argparse
import json
import math
import statistics
import sys
import time
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from activeslam import get_planner, load_scenario, metrics, simulate
from activeslam.belief import Belief
from activeslam.ekf import DEFAULT_UPDATE
from activeslam.observers import OnStep
from activeslam.options import parse_option
from activeslam.planning import Planner
from activeslam.scenario import with_filter_update

WORLDS = ("world-35", "random-20m", "grid-100", "em-40")
PLANNERS = ("active", "lawnmower", "explore")


def planner_of(label: str) -> Planner:
    """The planner a ``--planners`` entry names: ``NAME`` or ``NAME:key=value,...`` (each
    value read as on the command line's ``-o``)."""
    name, _, options = label.partition(":")
    return get_planner(name, **dict(parse_option(text) for text in options.split(",") if text))


def one_run(
    world_name: str, planner: str, seed: int, steps: int, update: str = DEFAULT_UPDATE
) -> dict[str, Any]:
    """The truth-scored metrics of one closed-loop run, the filter updating by ``update``."""
    scenario = with_filter_update(load_scenario(world_name), update)
    run = simulate(scenario, planner_of(planner), steps=None if scenario.max_distance else steps, seed=seed)
    belief = run.final_belief
    nees = metrics.landmark_nees(belief, scenario.landmarks)
    dof = 2 * len(belief.landmark_ids)
    return {
        "world": world_name,
        "filter_update": update,
        "planner": planner,
        "seed": seed,
        "steps": int(run.controls.shape[0]),
        "distance": run.path_length,
        "mapped": run.mapped,
        "mapped_fraction": run.mapped / run.num_landmarks,
        "world_error": metrics.world_error(belief, scenario.landmarks, scenario.prior_std),
        "world_uncertainty": run.final_world_uncertainty,
        "landmark_nees_per_dof": nees / dof if dof and math.isfinite(nees) else None,
        "steps_to_90": metrics.steps_to_90(run.mapped_per_step, run.num_landmarks),
        "distance_to_90": metrics.distance_to_90(run.mapped_per_step, run.true_poses, run.num_landmarks),
        "median_decision_seconds": float(np.median(run.planning_seconds)),
    }


def paired(first: list[float], other: list[float]) -> dict[str, float | None]:
    """Mean of ``first − other`` and its 95 % interval (Student's t over the pairs; ``None``
    with fewer than two pairs)."""
    differences = np.asarray(first) - np.asarray(other)
    mean = float(differences.mean())
    if len(differences) < 2:
        return {"mean": mean, "low": None, "high": None}
    half = float(
        stats.t.ppf(0.975, len(differences) - 1) * differences.std(ddof=1) / math.sqrt(len(differences))
    )
    return {"mean": mean, "low": mean - half, "high": mean + half}


def decision_cost(world_name: str, planner: str, steps: int) -> dict[str, Any]:
    """Median CPU time of a decision of ``planner`` and of ``hybrid`` (N0 = 3) on the same
    beliefs: those of ``planner``'s closed-loop run (seed 0), replayed in order through a
    fresh copy of it (which makes the run's decisions again, a check) and through hybrid,
    each decision timed by the thread's CPU clock (the machine is shared, so wall time
    would count other processes' work)."""
    scenario = load_scenario(world_name)
    beliefs: list[Belief] = []
    run = simulate(
        scenario,
        planner_of(planner),
        steps=None if scenario.max_distance else steps,
        seed=0,
        observers=[OnStep(lambda k, belief: beliefs.append(belief))],
    )
    decisions = run.controls.shape[0]
    replayed, reference = planner_of(planner), get_planner("hybrid", horizon=3)
    own_seconds, hybrid_seconds, replans = [], [], 0
    for k, belief in enumerate(beliefs[:decisions]):
        started = time.thread_time()
        result = replayed.plan(belief, decisions - k, scenario.problem)
        own_seconds.append(time.thread_time() - started)
        assert result.sequence_indices is not None
        assert result.sequence_indices[0] == run.control_indices[k], "the replay departs from the run"
        replans += bool(result.details.get("replanned", True))
        started = time.thread_time()
        reference.plan(belief, decisions - k, scenario.problem)
        hybrid_seconds.append(time.thread_time() - started)
    own, other = statistics.median(own_seconds), statistics.median(hybrid_seconds)
    return {
        "world": world_name,
        "planner": planner,
        "decisions": decisions,
        "replans": replans,
        "median_seconds": own,
        "hybrid_median_seconds": other,
        "ratio_of_medians": own / other,
        "mean_seconds": float(np.mean(own_seconds)),
        "hybrid_mean_seconds": float(np.mean(hybrid_seconds)),
        "ratio_of_means": float(np.mean(own_seconds) / np.mean(hybrid_seconds)),
    }


def summarise(runs: list[dict[str, Any]], planners: list[str]) -> dict[str, Any]:
    """Means per (world, planner) and paired differences of world_error against the first planner."""
    summary: dict[str, Any] = {}
    for world_name in sorted({r["world"] for r in runs}):
        table: dict[str, Any] = {}
        common = set.intersection(
            *({r["seed"] for r in runs if r["world"] == world_name and r["planner"] == p} for p in planners)
        )
        if not common:
            continue  # no seed that every planner has run yet
        by_planner = {
            p: sorted(
                (r for r in runs if r["world"] == world_name and r["planner"] == p and r["seed"] in common),
                key=lambda r: r["seed"],
            )
            for p in planners
        }
        for p, rows in by_planner.items():
            nees = [r["landmark_nees_per_dof"] for r in rows if r["landmark_nees_per_dof"] is not None]
            table[p] = {
                "runs": len(rows),
                "mapped_fraction": float(np.mean([r["mapped_fraction"] for r in rows])),
                "world_error": float(np.mean([r["world_error"] for r in rows])),
                "world_error_per_seed": [round(r["world_error"], 1) for r in rows],
                "world_uncertainty": float(np.mean([r["world_uncertainty"] for r in rows])),
                "landmark_nees_per_dof": float(np.mean(nees)) if nees else None,
                "distance": float(np.mean([r["distance"] for r in rows])),
            }
        scenario = load_scenario(world_name)
        problem = scenario.problem
        table["anchor_floor"] = metrics.anchor_floor(
            problem.motion, problem.sensor, problem.controls, scenario.pose, scenario.landmarks
        )
        first = planners[0]
        for p in planners[1:]:
            table[f"{first} - {p}"] = paired(
                [r["world_error"] for r in by_planner[first]], [r["world_error"] for r in by_planner[p]]
            )
        summary[world_name] = table
    return summary


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", nargs="+", default=list(WORLDS))
    parser.add_argument("--planners", nargs="+", default=list(PLANNERS))
    parser.add_argument("--seeds", type=int, default=20)
    parser.add_argument("--first-seed", type=int, default=0)
    parser.add_argument(
        "--filter-update", default=DEFAULT_UPDATE, help="[filter] update of every run (e.g. invariant)"
    )
    parser.add_argument("--steps", type=int, default=500)
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-cost", action="store_true", help="skip the decision-cost measurement")
    parser.add_argument("--no-runs", action="store_true", help="summarise the journal only")
    parser.add_argument("--journal", type=Path, required=True, help="JSON lines: each run as it ends")
    parser.add_argument("--out", type=Path, default=None)
    parser.add_argument(
        "--cost-journal", type=Path, default=None, help="JSON lines of decision costs measured before"
    )
    args = parser.parse_args()
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    done = [r for r in read_journal(args.journal) if update_of(r) == args.filter_update]
    keys = {(r["world"], r["planner"], r["seed"]) for r in done}
    # seed by seed, so that a run stopped part way leaves every world and planner alike
    jobs = [
        (w, p, s, args.steps, args.filter_update)
        for s in seeds
        for w in args.worlds
        for p in args.planners
        if (w, p, s) not in keys and not args.no_runs
    ]
    if jobs:
        with ProcessPoolExecutor(args.workers) as pool, args.journal.open("a") as journal:
            futures = [pool.submit(one_run, *job) for job in jobs]
            for future in as_completed(futures):
                journal.write(json.dumps(future.result()) + "\n")
                journal.flush()
    runs = [
        r
        for r in read_journal(args.journal)
        if update_of(r) == args.filter_update
        and r["world"] in args.worlds
        and r["planner"] in args.planners
        and r["seed"] in seeds
    ]
    summary = summarise(runs, args.planners)
    cost = [] if args.cost_journal is None else read_journal(args.cost_journal)
    if not args.no_cost:
        with ProcessPoolExecutor(args.workers) as pool:
            cost += list(
                pool.map(
                    decision_cost,
                    args.worlds,
                    [args.planners[0]] * len(args.worlds),
                    [args.steps] * len(args.worlds),
                )
            )
    report = {
        "command": "python benchmarks/active_slam.py "
        + " ".join(Path(a).name if "/" in a else a for a in sys.argv[1:]),
        "filter_update": args.filter_update,
        "seeds": sorted({r["seed"] for r in runs}),
        "steps": args.steps,
        "planners": args.planners,
        "summary": summary,
        "decision_cost": cost,
        "runs": runs,
    }
    print(json.dumps({"summary": summary, "decision_cost": cost}, indent=1))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=1) + "\n")
    return 0


def update_of(row: dict[str, Any]) -> str:
    """The filter update of a journal's run (rows from before the option: the default)."""
    return str(row.get("filter_update", DEFAULT_UPDATE))


def read_journal(path: Path) -> list[dict[str, Any]]:
    """The runs recorded in the journal so far (none if it does not exist)."""
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


if __name__ == "__main__":
    raise SystemExit(main())
