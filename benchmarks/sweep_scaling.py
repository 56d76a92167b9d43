"""One worker against the local pool of two (and Dask), as a user of ``activeslam`` waits.

    python benchmarks/sweep_scaling.py --json scaling.json [--repeats 3] [--sweeps short,table1] [--dask]

Two sweeps, both the built-in Table I sweep (circular, greedy and the hybrid MPC with
N0 = 3 on ``paper-3`` and ``paper-7``): ``short``, 24 seeds of 60-step runs (144 runs of
0.01 to 0.3 s), and ``table1``, the README's 20 seeds of 50 and 500 steps (240 runs).
Each configuration is one fresh ``activeslam table1 --seeds K --steps S --workers N``
process (``--dask local --workers N`` with ``--dask``), timed from its start to its exit:
interpreter start, imports, starting the workers, the runs, the table. ``--workers 1``
is a pool of one spawned worker; ``--workers 2`` the local pool of two. The
configurations are interleaved (1, 2, 1, 2, …) so that the load of a shared machine falls
on all alike. The speed-up ``t(1 worker) / t(2 workers)`` comes from the best time of
each (other work only ever adds time) and, for comparison, from the medians. Beside the
wall-clock time each run reports the CPU seconds of the process and its workers, which
other work on the machine hardly changes, and the load average before it started.
"""

from __future__ import annotations

import argparse
import json
import os
import platform
import resource
import statistics
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

SWEEPS = {"short": (24, "60"), "table1": (20, "50,500")}
"""Name: (seeds, steps) of the ``activeslam table1`` sweep."""


def command(sweep: str, workers: int, dask: bool) -> list[str]:
    """The ``activeslam table1`` command of one configuration."""
    seeds, steps = SWEEPS[sweep]
    executor = ["--dask", "local"] if dask else []
    return [
        sys.executable,
        "-m",
        "activeslam",
        "table1",
        "--seeds",
        str(seeds),
        "--steps",
        steps,
        *executor,
        "--workers",
        str(workers),
        "--json",
    ]


def measure(sweep: str, workers: int, dask: bool) -> dict[str, float]:
    """Wall-clock and CPU seconds of one configuration in a fresh process."""
    load = os.getloadavg()[0]
    before = resource.getrusage(resource.RUSAGE_CHILDREN)
    started = time.perf_counter()
    done = subprocess.run(command(sweep, workers, dask), capture_output=True, text=True)
    seconds = time.perf_counter() - started
    after = resource.getrusage(resource.RUSAGE_CHILDREN)
    if done.returncode != 0:
        raise SystemExit(f"{' '.join(command(sweep, workers, dask))} failed:\n{done.stderr}")
    json.loads(done.stdout)  # the table: every run succeeded
    cpu = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
    return {"seconds": seconds, "cpu_seconds": cpu, "load_before": load}


def processor() -> str:
    """The CPU's model name (from ``/proc/cpuinfo`` where there is one)."""
    cpuinfo = Path("/proc/cpuinfo")
    if cpuinfo.exists():
        for line in cpuinfo.read_text(encoding="utf-8").splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    return platform.processor()


def summary(times: dict[int, list[dict[str, float]]]) -> dict[str, Any]:
    """Every time of one executor on one sweep, and its speed-ups from 1 to 2 workers."""
    best = {n: min(t["seconds"] for t in times[n]) for n in times}
    median = {n: statistics.median(t["seconds"] for t in times[n]) for n in times}
    return {
        "runs": {str(n): times[n] for n in times},
        "best_seconds": {str(n): best[n] for n in times},
        "median_seconds": {str(n): median[n] for n in times},
        "median_cpu_seconds": {str(n): statistics.median(t["cpu_seconds"] for t in times[n]) for n in times},
        "speedup": best[1] / best[2],
        "speedup_of_medians": median[1] / median[2],
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--repeats", type=int, default=3, help="times each configuration runs (default 3)")
    parser.add_argument("--sweeps", default="short,table1", help="comma-separated: short, table1")
    parser.add_argument("--dask", action="store_true", help="also Dask LocalClusters of 1 and 2 workers")
    parser.add_argument("--json", metavar="FILE", help="write the results as JSON")
    args = parser.parse_args()
    sweeps = args.sweeps.split(",")
    if unknown := set(sweeps) - set(SWEEPS):
        parser.error(f"unknown sweeps: {', '.join(sorted(unknown))}")
    executors = {"local": False, **({"dask": True} if args.dask else {})}
    measure("short", 1, False)  # warm-up: compiled kernels cached on disk, imports in the page cache
    times = {(s, e): {1: [], 2: []} for s in sweeps for e in executors}
    for repeat in range(args.repeats):
        for sweep in sweeps:
            for workers in (1, 2):
                for executor, dask in executors.items():
                    result = measure(sweep, workers, dask)
                    times[sweep, executor][workers].append(result)
                    print(
                        f"repeat {repeat + 1}: {sweep:<6} {executor:<5} {workers} worker(s): "
                        f"{result['seconds']:6.1f} s, {result['cpu_seconds']:6.1f} s CPU "
                        f"(load {result['load_before']:.1f})",
                        flush=True,
                    )
    report: dict[str, Any] = {
        "sweeps": {name: {"seeds": seeds, "steps": steps} for name, (seeds, steps) in SWEEPS.items()},
        "cpus": os.cpu_count(),
        "machine": platform.machine(),
        "processor": processor(),
        "python": platform.python_version(),
        "repeats": args.repeats,
        "results": {},
    }
    for (sweep, executor), runs in times.items():
        result = summary(runs)
        report["results"][f"{sweep}/{executor}"] = result
        print(
            f"{sweep:<6} {executor:<5}: 1 worker {result['best_seconds']['1']:.1f} s, "
            f"2 workers {result['best_seconds']['2']:.1f} s (best of {args.repeats}): "
            f"speed-up {result['speedup']:.2f} ({result['speedup_of_medians']:.2f} of the medians)"
        )
    if args.json:
        Path(args.json).write_text(json.dumps(report, indent=2) + "\n", encoding="utf-8")
        print(f"written to {args.json}")


if __name__ == "__main__":
    main()
