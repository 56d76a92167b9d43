"""Scaling of a CPU-bound sweep from 1 to 2 workers, the local pool and Dask side by side.

    python benchmarks/sweep_scaling.py --json scaling.json [--seeds 48] [--steps 150] [--repeats 3]

The sweep is the MPC of Table I (``hybrid``, N0 = 3) on ``paper-7``, one run per seed:
every run is pure computation in the worker, so the ideal speed-up from 1 to 2 workers is
2. Each configuration runs the same sweep into a fresh in-memory store, timed as a user
of ``activeslam sweep`` waits: for the pool (a ``ProcessPoolExecutor`` of 1 or 2 spawned
processes), from creating it (process start-up and imports included) to the last stored
run; for Dask, from starting the ``LocalCluster`` (single-threaded worker processes on
127.0.0.1) to the last stored run.
The configurations are interleaved (pool 1, Dask 1, pool 2, Dask 2, repeated) so that the
load of a shared machine falls on all of them alike. The speed-up ``t(1 worker) /
t(2 workers)`` is computed from the best time of each configuration (other work on the
machine only ever adds time) and, for comparison, from the medians; both are printed and
written to JSON with every time. Report the ratios, not the times: the times depend on
the machine.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import statistics
import time
from collections.abc import Callable
from pathlib import Path

from activeslam.executors import SweepResult, dask_executor, local_pool, run_sweep
from activeslam.store import ResultStore
from activeslam.sweepfile import Sweep, sweep_from_tables


def study(seeds: int, steps: int) -> Sweep:
    """The benchmark's sweep: ``seeds`` runs of the hybrid MPC on paper-7."""
    return sweep_from_tables(
        {
            "name": "scaling",
            "scenarios": ["paper-7"],
            "planners": [{"name": "hybrid", "options": {"horizon": 3}}],
            "steps": steps,
            "seeds": seeds,
        }
    )


def _check(sweep: Sweep, result: SweepResult) -> None:
    if result.ran != len(sweep.runs) or result.failed:
        raise SystemExit(f"the sweep did not complete: {result}")


def on_pool(sweep: Sweep, workers: int) -> float:
    """Seconds of the sweep over a local process pool of ``workers`` processes (a pool of
    one process for 1, not this process: the same start-up and hand-over as for 2)."""
    started = time.perf_counter()
    with local_pool(workers) as pool, ResultStore(":memory:") as store:
        result = run_sweep(sweep, store, executor=pool)
        _check(sweep, result)
    return time.perf_counter() - started


def on_dask(sweep: Sweep, workers: int) -> float:
    """Seconds of the sweep on a LocalCluster of ``workers`` processes, its start included."""
    started = time.perf_counter()
    with dask_executor("local", workers=workers) as executor, ResultStore(":memory:") as store:
        result = run_sweep(sweep, store, executor=executor)
        _check(sweep, result)
    return time.perf_counter() - started


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--seeds", type=int, default=48, help="runs in the sweep (default 48)")
    parser.add_argument("--steps", type=int, default=150, help="steps per run (default 150)")
    parser.add_argument("--repeats", type=int, default=3, help="times each configuration runs (default 3)")
    parser.add_argument("--json", metavar="FILE", help="write the results as JSON")
    args = parser.parse_args()
    sweep = study(args.seeds, args.steps)
    ways: dict[str, Callable[[Sweep, int], float]] = {"pool": on_pool, "dask": on_dask}
    # warm-up: compiled kernels cached on disk and imports in the page cache for everyone
    on_pool(study(2, 5), 1)
    times: dict[str, dict[int, list[float]]] = {way: {1: [], 2: []} for way in ways}
    for repeat in range(args.repeats):
        for workers in (1, 2):
            for way, run in ways.items():
                seconds = run(sweep, workers)
                times[way][workers].append(seconds)
                print(f"repeat {repeat + 1}: {way:<4} {workers} worker(s): {seconds:6.1f} s", flush=True)
    result = {
        "sweep": {
            "scenario": "paper-7",
            "planner": "hybrid(horizon=3)",
            "runs": args.seeds,
            "steps": args.steps,
        },
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
        "python": platform.python_version(),
        "repeats": args.repeats,
        "executors": {},
    }
    for way in ways:
        best = {n: min(times[way][n]) for n in (1, 2)}
        median = {n: statistics.median(times[way][n]) for n in (1, 2)}
        result["executors"][way] = {
            "seconds": {str(n): times[way][n] for n in (1, 2)},
            "speedup": best[1] / best[2],
            "efficiency": best[1] / best[2] / 2,
            "speedup_of_medians": median[1] / median[2],
        }
        print(
            f"{way:<4}: 1 → 2 workers speed-up {best[1] / best[2]:.2f} (best times; ideal 2, "
            f"efficiency {best[1] / best[2] / 2:.0%}), {median[1] / median[2]:.2f} (medians)"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")
        print(f"written to {args.json}")


if __name__ == "__main__":
    main()
