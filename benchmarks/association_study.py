"""Unknown data association in closed loop: wrong associations by method, clutter and planner.

    python benchmarks/association_study.py --worlds bailey-densemap
        [--methods nearest jcbb jcbb:gate_probability=0.8647 ...] [--clutter 0 2]
        [--planners waypoints greedy ...] [--seeds 20] [--steps N] [--workers 2]
        --journal study.jsonl [--out docs/benchmarks/association_study.json]

Each (world, method, clutter rate, planner, seed) runs in closed loop: the built-in world
with ``[association]`` set to the method (``NAME`` with its default gates, or
``NAME:key=value,...`` with those settings changed) and the range-bearing
sensor's ``clutter_rate`` set to the rate (false alarms per step), rebuilt from the
scenario's own tables (:func:`with_association`), for ``--steps`` steps (default: the
scenario's own; ``em-40``-like ``max_distance`` worlds end at their budget). The run's
association counts (``correct``, ``wrong``, ``new``, ``spurious``, ``dropped``) are kept with
the map RMSE, the landmarks' NEES per degree of freedom and ``world_error``
(docs/association.md says what each counts). The seed fixes the run's noise, clutter
included, so that every method and planner of a seed meets the same world: paired
differences over the seeds (95 % Student-t intervals) compare ``nearest − jcbb`` for each
(world, clutter, planner), and, for each (world, method, clutter), every planner against
the first listed that the world can run (``waypoints`` needs a ``[route]``).

Each run is appended to ``--journal`` (JSON lines) as it ends, seed by seed, and runs
already there are not made again: a study stopped part way resumes, and ``--no-runs``
summarises what the journal holds (paired over the seeds every member of a pair has).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from pathlib import Path
from typing import Any

import numpy as np
from scipy import stats

from activeslam import get_planner, load_scenario, simulate
from activeslam.cli import WORKERS, BoundedFlag
from activeslam.errors import ActiveSlamError
from activeslam.options import Option, parse_option
from activeslam.planning import Planner
from activeslam.scenario import RUN_STEPS, Scenario, scenario_from_tables
from activeslam.sweepfile import SEED, SEED_COUNT

WORLDS = ("bailey-densemap",)
METHODS = ("nearest", "jcbb")
CLUTTER = (2.0,)
PLANNERS = ("waypoints",)
CLUTTER_RATE = Option("number", None, "False alarms per step.", minimum=0.0, name="clutter")
"""``--clutter``: a rate; its upper bound is the sensor's own (checked with each variant)."""
ROUTE_PLANNERS = ("waypoints",)
"""Planners that follow the scenario's ``[route]``: run only on a world that has one."""
MEASURES = (
    "wrong",
    "wrong_fraction",
    "spurious",
    "dropped",
    "correct",
    "map_rmse",
    "landmark_nees_per_dof",
    "world_error",
    "mapped_fraction",
)
"""The per-run values the summary averages and pairs."""
KEY = ("world", "method", "clutter", "planner")


def with_association(scenario: Scenario, method: str, clutter_rate: float) -> Scenario:
    """``scenario`` with the ``[association]`` a ``--methods`` entry names, ``NAME`` or
    ``NAME:key=value,...`` (``jcbb:gate_probability=0.8647``; every setting not given the
    scenario's own), and the sensor's ``clutter_rate`` set, rebuilt from its tables and
    named ``name [method, clutter c]``; a bad setting is the scenario's one-line error."""
    name, _, options = method.partition(":")
    settings = dict(parse_option(text) for text in options.split(",") if text)
    tables = dict(scenario.document)
    tables["association"] = {**tables.get("association", {}), **settings, "method": name}
    sensor = {k: v for k, v in tables["sensor"].items() if k != "clutter_rate"}
    if clutter_rate:
        sensor["clutter_rate"] = clutter_rate
    tables["sensor"] = sensor
    return scenario_from_tables(
        tables, source=scenario.source, name=f"{scenario.name} [{method}, clutter {clutter_rate:g}]"
    )


def planner_of(label: str) -> Planner:
    """The planner a ``--planners`` entry names: ``NAME`` or ``NAME:key=value,...``."""
    name, _, options = label.partition(":")
    return get_planner(name, **dict(parse_option(text) for text in options.split(",") if text))


def runs_on(world_name: str, planner: str) -> bool:
    """Whether ``planner`` runs on the world: a route follower only where it has a ``[route]``."""
    return planner.partition(":")[0] not in ROUTE_PLANNERS or load_scenario(world_name).route is not None


def one_run(
    world_name: str, method: str, clutter: float, planner: str, seed: int, steps: int | None
) -> dict[str, Any]:
    """The association counts and truth-scored metrics of one closed-loop run."""
    scenario = with_association(load_scenario(world_name), method, clutter)
    started = time.process_time()
    run = simulate(scenario, planner_of(planner), steps=None if scenario.max_distance else steps, seed=seed)
    counts = run.association_counts
    matched = counts["correct"] + counts["wrong"]
    nees, dof = run.landmark_nees, run.landmark_nees_dof
    return {
        "world": world_name,
        "method": method,
        "clutter": clutter,
        "planner": planner,
        "seed": seed,
        "steps": int(run.controls.shape[0]),
        **counts,
        "wrong_fraction": counts["wrong"] / matched if matched else 0.0,
        "spurious_in_map": run.spurious,
        "mapped_fraction": run.mapped / run.num_landmarks,
        "map_rmse": finite_or_none(run.map_rmse),
        "landmark_nees_per_dof": finite_or_none(nees / dof) if dof else None,
        "world_error": run.world_error,
        "distance": run.path_length,
        "cpu_seconds": time.process_time() - started,
    }


def finite_or_none(value: float) -> float | None:
    """``value`` as a float, ``None`` where not finite (JSON has no NaN)."""
    return float(value) if math.isfinite(value) else None


def paired(first: Sequence[float], other: Sequence[float]) -> dict[str, float | int | None]:
    """Mean of ``first − other`` over the pairs and its 95 % interval (Student's t; ``None``
    with fewer than two pairs), with the number of pairs."""
    differences = np.asarray(first, dtype=float) - np.asarray(other, dtype=float)
    if differences.size == 0:
        return {"pairs": 0, "mean": None, "low": None, "high": None}
    mean = float(differences.mean())
    if differences.size < 2:
        return {"pairs": 1, "mean": mean, "low": None, "high": None}
    half = float(
        stats.t.ppf(0.975, differences.size - 1) * differences.std(ddof=1) / math.sqrt(differences.size)
    )
    return {"pairs": int(differences.size), "mean": mean, "low": mean - half, "high": mean + half}


def label(key: Iterable[Any]) -> str:
    """A summary entry's name: the key's parts joined by ``/``."""
    return " / ".join(f"{part:g}" if isinstance(part, float) else str(part) for part in key)


def paired_measures(rows: Sequence[dict[str, Any]], others: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """Every measure of :data:`MEASURES` paired ``rows − others`` by seed, over the seeds
    both have and where both have the measure (NEES and RMSE are missing with no map)."""
    by_seed = {r["seed"]: r for r in others}
    pairs = [(r, by_seed[r["seed"]]) for r in rows if r["seed"] in by_seed]
    result: dict[str, Any] = {"seeds": sorted(r["seed"] for r, _ in pairs)}
    for measure in MEASURES:
        kept = [
            (a[measure], b[measure]) for a, b in pairs if a[measure] is not None and b[measure] is not None
        ]
        result[measure] = paired([a for a, _ in kept], [b for _, b in kept])
    return result


def summarise(
    runs: Sequence[dict[str, Any]], methods: Sequence[str], planners: Sequence[str]
) -> dict[str, Any]:
    """Means per (world, method, clutter, planner); paired, per (world, clutter, planner),
    the first of ``methods`` against each other (``nearest − jcbb``), and, per (world,
    method, clutter), the first of ``planners`` the world has runs of against each other."""
    groups: dict[tuple[Any, ...], list[dict[str, Any]]] = {}
    for r in sorted(runs, key=lambda r: r["seed"]):
        groups.setdefault(tuple(r[k] for k in KEY), []).append(r)
    means: dict[str, Any] = {}
    for key, rows in groups.items():
        entry: dict[str, Any] = {"runs": len(rows), "seeds": [r["seed"] for r in rows]}
        for measure in (*MEASURES, "new", "steps", "cpu_seconds"):
            values = [r[measure] for r in rows if r[measure] is not None]
            entry[measure] = float(np.mean(values)) if values else None
        entry["wrong_per_seed"] = [r["wrong"] for r in rows]
        means[label(key)] = entry
    between_methods: dict[str, Any] = {}
    between_planners: dict[str, Any] = {}
    for world, method, clutter, planner in groups:
        first_method = methods[0]
        if method != first_method:
            name = f"{label((world, clutter, planner))}: {first_method} - {method}"
            between_methods[name] = paired_measures(
                groups.get((world, first_method, clutter, planner), []),
                groups[(world, method, clutter, planner)],
            )
        reference = next(p for p in planners if (world, method, clutter, p) in groups)
        if planner != reference:
            name = f"{label((world, method, clutter))}: {reference} - {planner}"
            between_planners[name] = paired_measures(
                groups[(world, method, clutter, reference)], groups[(world, method, clutter, planner)]
            )
    return {"means": means, "methods": between_methods, "planners": between_planners}


def read_journal(path: Path) -> list[dict[str, Any]]:
    """The runs recorded in the journal so far (none if it does not exist)."""
    if not path.exists():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--worlds", nargs="+", default=list(WORLDS), help="built-in scenarios")
    parser.add_argument(
        "--methods",
        nargs="+",
        default=list(METHODS),
        help="[association] methods, NAME or NAME:key=value,... (jcbb:gate_probability=0.8647); "
        "the first is paired against each other",
    )
    parser.add_argument(
        "--clutter",
        nargs="+",
        type=BoundedFlag("--clutter", CLUTTER_RATE),
        default=list(CLUTTER),
        help=f"false alarms per step; {CLUTTER_RATE.describe()}",
    )
    parser.add_argument(
        "--planners",
        nargs="+",
        default=list(PLANNERS),
        help="NAME or NAME:key=value,...; the first a world can run is paired against each other",
    )
    parser.add_argument("--seeds", type=BoundedFlag("--seeds", SEED_COUNT), default=20)
    parser.add_argument("--first-seed", type=BoundedFlag("--first-seed", SEED), default=0)
    parser.add_argument(
        "--steps",
        type=BoundedFlag("--steps", RUN_STEPS),
        default=None,
        help="run length (default: the scenario's)",
    )
    parser.add_argument("--workers", type=BoundedFlag("--workers", WORKERS), default=2)
    parser.add_argument("--no-runs", action="store_true", help="summarise the journal only")
    parser.add_argument("--journal", type=Path, required=True, help="JSON lines: each run as it ends")
    parser.add_argument("--out", type=Path, default=None)
    args = parser.parse_args()
    try:  # every variant and planner built once before any run: a bad one is one line
        for world in args.worlds:
            for method in args.methods:
                for clutter in args.clutter:
                    with_association(load_scenario(world), method, clutter)
        for planner in args.planners:
            planner_of(planner)
    except ActiveSlamError as exc:
        parser.error(str(exc))
    if args.no_runs and not args.journal.exists():
        parser.error(f"--no-runs: the journal {args.journal} does not exist")
    seeds = range(args.first_seed, args.first_seed + args.seeds)
    wanted = [
        (w, m, c, p)
        for w in args.worlds
        for m in args.methods
        for c in args.clutter
        for p in args.planners
        if runs_on(w, p)
    ]

    if not wanted:
        parser.error(
            f"no world of {args.worlds} can run a planner of {args.planners} (waypoints needs a [route])"
        )

    def selected(r: dict[str, Any]) -> bool:
        return tuple(r[k] for k in KEY) in wanted and r["seed"] in seeds and r["steps_asked"] == args.steps

    done = {(*(r[k] for k in KEY), r["seed"]) for r in read_journal(args.journal) if selected(r)}
    # seed by seed, so that a study stopped part way leaves every case alike
    jobs = [(*case, s) for s in seeds for case in wanted if (*case, s) not in done and not args.no_runs]
    if jobs:
        with ProcessPoolExecutor(args.workers) as pool, args.journal.open("a") as journal:
            futures = [pool.submit(one_run, *job, args.steps) for job in jobs]
            for future in as_completed(futures):
                journal.write(json.dumps({**future.result(), "steps_asked": args.steps}) + "\n")
                journal.flush()
    runs = [r for r in read_journal(args.journal) if selected(r)]
    summary = summarise(runs, args.methods, args.planners)
    report = {
        "command": "python benchmarks/association_study.py "
        + " ".join(Path(a).name if "/" in a else a for a in sys.argv[1:]),
        "seeds": sorted({r["seed"] for r in runs}),
        "steps": args.steps,
        "summary": summary,
        "runs": runs,
    }
    print(json.dumps(summary, indent=1))
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps(report, indent=1) + "\n")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
