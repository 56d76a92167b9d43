"""Per-decision time of the look-ahead engine against the naive filterpy enumeration.

    python benchmarks/lookahead.py --json bench.json [--quick | --goals] [--cold-only | --per-node-only]
                                   [--cold-runs K] [--closed-loop]

For each case (landmarks m, controls |U|, horizon N) the naive search (naive.py: deep-copy
a filterpy EKF per sequence and step it N times) and the engine make the same decision
from the same belief, interleaved, several repetitions; the medians and their ratio are
reported, with the tree nodes, the engine's peak memory (tracemalloc) and whether both
found the same optimum (objective to 1e-9 relative, the same tie-broken sequence). The
naive search is skipped where it would take over a minute (estimated from the previous
horizon), and the row says so.

m = 3 and m = 7 are the paper-shaped scenarios (every landmark visible, as in the paper's
§VI). m = 20 and m = 50 are larger maps (a jittered grid, 6 m apart) seen through a 9 m
sensor range, so about as many landmarks are observed per step as in paper-7 while the
state grows; one more row has m = 50 all visible (the dense, cubic case).

Those are warm times: one process, after a first decision. The cold table times the
first decision of a fresh process: each of K fresh interpreters (default 5; medians)
imports numpy, filterpy and activeslam and builds the problem, untimed, then times one
decision, of one side only: the naive search, the engine as installed (its kernels
compiled ahead of time when the build could), the engine with numba compiling the kernels
just in time (from numba's on-disk cache), or the engine's numpy backend. The sides take
turns, after one discarded round that fills numba's cache and the OS's file cache. The
cold ratio is naive cold / engine cold; the warm ratio of the same case stands beside it.

The small search against the large: hybrid's decision (N0 = 3) and the N = 5 search on the
same paper-7 belief with one engine, interleaved, cost per node in CPU time (the goal) and
in wall time. ``--goals`` runs only the cases the goals read; ``--per-node-only`` only that
comparison.
"""

from __future__ import annotations

import time

STARTED = time.perf_counter()  # a cold child reports how long its imports took

import os

# Both sides single-threaded: OpenBLAS threads fighting over a shared 2-core machine make
# the naive search's n × n matrix products erratic, and the engine's kernels use no BLAS.
for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import math
import statistics
import subprocess
import sys
import tracemalloc
from dataclasses import dataclass
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))

from naive import naive_search

from activeslam import Belief, get_objective, get_sensor_model, load_scenario, lookahead
from activeslam.lookahead import DEFAULT_MEMORY_MB, LookaheadEngine, compiled_kernels
from activeslam.planning import PlanningProblem
from activeslam.simulate import initial_belief

SAME_OPTIMUM = 1e-9
"""Relative agreement required of the two optimal objectives."""
BASELINE_LIMIT_S = 60.0
"""Skip the naive search where it would take longer than this."""
TURN_RATES = {3: [-0.4, 0.0, 0.4], 7: [-0.6, -0.4, -0.2, 0.0, 0.2, 0.4, 0.6]}


@dataclass(frozen=True)
class Problem:
    label: str
    belief: Belief
    problem: PlanningProblem
    visible: str


def paper_problem(m: int, controls: int) -> Problem:
    scenario = load_scenario(f"paper-{m}")
    u = np.array([[1.0, turn] for turn in TURN_RATES[controls]])
    return Problem(
        f"paper-{m}", initial_belief(scenario, 0), PlanningProblem(scenario.motion, scenario.sensor, u), "all"
    )


def map_problem(m: int, controls: int, max_range: float | None) -> Problem:
    """A jittered grid of m landmarks 6 m apart around the robot, all in the state."""
    rng = np.random.default_rng(m)
    side = math.ceil(math.sqrt(m))
    grid = np.array([(i, j) for i in range(side) for j in range(side)][:m], dtype=float)
    landmarks = 6.0 * (grid - grid.mean(axis=0)) + rng.uniform(-1.5, 1.5, size=(m, 2)) + [0.5, 0.5]
    n = 3 + 2 * m
    spread = rng.normal(scale=0.05, size=(n, 6))
    variances = np.concatenate([[1e-4, 1e-4, 1e-5], np.full(2 * m, 0.05)])
    cov = spread @ spread.T + np.diag(variances)
    belief = Belief(np.concatenate([[0.0, 0.0, 0.0], landmarks.ravel()]), cov, tuple(range(m)))
    base = load_scenario("paper-7")
    sensor = get_sensor_model("range_bearing", noise_std=[1.5, 0.02], max_range=max_range)
    u = np.array([[1.0, turn] for turn in TURN_RATES[controls]])
    seen = int(sensor.visible(np.zeros(3), landmarks).sum())
    label = f"map-{m}" + ("" if max_range is None else f" ({max_range:g} m range)")
    return Problem(
        label,
        belief,
        PlanningProblem(base.motion, sensor, u),
        "all" if max_range is None else f"{seen} at start",
    )


TRACE = get_objective("trace")
Decision = tuple[tuple[int, ...], float, int]
"""The optimal sequence, its objective and the tree nodes evaluated."""


def engine_for(case: Problem, backend: str = "numba") -> LookaheadEngine:
    """The engine a look-ahead planner builds for a run (once, at the run's first decision)."""
    return LookaheadEngine(case.problem, TRACE, backend=backend)


def engine_decision(engine: LookaheadEngine, case: Problem, horizon: int) -> Decision:
    """One decision as a planner makes it: one search with the run's engine."""
    found = engine.search(case.belief, horizon)
    return found.indices, found.objective, found.nodes


def first_decision(case: Problem, horizon: int, backend: str = "numba") -> Decision:
    """A run's first decision: the engine built, then one search."""
    return engine_decision(engine_for(case, backend), case, horizon)


def peak_mb(case: Problem, horizon: int) -> float:
    tracemalloc.start()
    first_decision(case, horizon)
    _, peak = tracemalloc.get_traced_memory()
    tracemalloc.stop()
    return peak / 2**20


def timed(function, *args):
    started = time.perf_counter()
    result = function(*args)
    return time.perf_counter() - started, result


def measure(case: Problem, horizon: int, estimate_s: float | None, repeats: int) -> dict:
    count = case.problem.controls.shape[0]
    run_baseline = estimate_s is None or estimate_s <= BASELINE_LIMIT_S
    engine = engine_for(case)
    baseline_times, engine_times = [], []
    baseline_result = engine_result = None
    # Fast cases get more repetitions (their medians are noisier), slow ones three.
    reps = (
        3 if (estimate_s or 0.0) >= 2.0 else min(max(repeats, int(3.0 / max(estimate_s or 0.05, 0.05))), 15)
    )
    for _ in range(reps if run_baseline else repeats):
        if run_baseline:
            seconds, baseline_result = timed(naive_search, case.belief, case.problem, horizon)
            baseline_times.append(seconds)
        seconds, engine_result = timed(engine_decision, engine, case, horizon)
        engine_times.append(seconds)
    assert engine_result is not None
    indices, objective, nodes = engine_result
    row = {
        "problem": case.label,
        "visible": case.visible,
        "m": case.belief.num_landmarks,
        "states": case.belief.num_states,
        "controls": count,
        "horizon": horizon,
        "engine_s": statistics.median(engine_times),
        "nodes": nodes,
        "engine_s_per_node": statistics.median(engine_times) / nodes,
        "peak_mb": peak_mb(case, horizon),
        "repeats": len(engine_times),
    }
    if run_baseline:
        assert baseline_result is not None
        row["baseline_s"] = statistics.median(baseline_times)
        row["ratio"] = row["baseline_s"] / row["engine_s"]
        row["same_optimum"] = bool(
            baseline_result[0] == indices
            and abs(baseline_result[1] - objective) <= SAME_OPTIMUM * abs(baseline_result[1])
        )
    else:
        row.update(
            baseline_s=None,
            ratio=None,
            same_optimum=None,
            skipped=f"naive search estimated at {estimate_s:.0f} s > {BASELINE_LIMIT_S:.0f} s",
        )
    return row


def sweep(cases: list[tuple[Problem, list[int]]], repeats: int) -> list[dict]:
    rows = []
    for case, horizons in cases:
        first_decision(case, 1)  # compile / warm caches outside the timings
        per_step = None
        for horizon in horizons:
            count = case.problem.controls.shape[0]
            estimate = None if per_step is None else per_step * count**horizon * horizon
            row = measure(case, horizon, estimate, repeats)
            if row["baseline_s"] is not None:
                per_step = row["baseline_s"] / (count**horizon * horizon)
            rows.append(row)
            print(format_row(row), flush=True)
    return rows


SMALL_SEARCH = ("paper-7", 7, 3, 5)
"""(problem, |U|, small N, large N): hybrid's decision (N0 = 3) on paper-7 against the
large search on the same belief, per node."""
PER_NODE_GOAL = 1.2
"""The small search may cost at most this many times the large one's cost per node."""


def small_against_large(rounds: int = 15) -> dict:
    """The cost per node of :data:`SMALL_SEARCH`'s small and large searches, warm, with one
    engine, interleaved: in each round as many small searches as make about the nodes of
    one large one, then the large one; medians over the rounds, of the process's CPU time
    (what the searches cost, whatever else the shared machine runs; the goal reads it) and
    of wall time."""
    problem, controls, small, large = SMALL_SEARCH
    case = paper_problem(int(problem.split("-")[1]), controls)
    engine = engine_for(case)
    nodes = {horizon: engine_decision(engine, case, horizon)[2] for horizon in (small, large)}
    batch = max(nodes[large] // nodes[small], 1)
    clocks = {"cpu": time.process_time, "wall": time.perf_counter}
    per_node: dict[tuple[str, int], list[float]] = {(c, h): [] for c in clocks for h in (small, large)}
    for _ in range(rounds):
        for horizon, searches in ((small, batch), (large, 1)):
            started = {c: clock() for c, clock in clocks.items()}
            for _ in range(searches):
                engine_decision(engine, case, horizon)
            for c, clock in clocks.items():
                per_node[c, horizon].append((clock() - started[c]) / (searches * nodes[horizon]))
    median = {key: statistics.median(values) for key, values in per_node.items()}
    return {
        "problem": problem,
        "controls": controls,
        "small_horizon": small,
        "large_horizon": large,
        "small_nodes": nodes[small],
        "large_nodes": nodes[large],
        "small_s_per_node": median["cpu", small],
        "large_s_per_node": median["cpu", large],
        "ratio": median["cpu", small] / median["cpu", large],
        "small_wall_s_per_node": median["wall", small],
        "large_wall_s_per_node": median["wall", large],
        "wall_ratio": median["wall", small] / median["wall", large],
        "rounds": rounds,
        "small_searches_per_round": batch,
    }


def format_small_against_large(row: dict) -> str:
    return (
        f"{row['problem']}, |U|={row['controls']}: N={row['small_horizon']} ({row['small_nodes']} nodes) "
        f"{row['small_s_per_node'] * 1e6:.2f} µs/node, N={row['large_horizon']} ({row['large_nodes']} nodes) "
        f"{row['large_s_per_node'] * 1e6:.2f} µs/node (CPU time): ratio {row['ratio']:.2f}; "
        f"wall time {row['small_wall_s_per_node'] * 1e6:.2f} and {row['large_wall_s_per_node'] * 1e6:.2f} "
        f"µs/node: ratio {row['wall_ratio']:.2f}"
    )


COLD_SIDES = ("naive", "engine", "engine-jit", "engine-numpy")
"""What a cold child times: the naive search, the engine as installed, the engine with its
kernels compiled by numba just in time, the engine's numpy backend."""


@dataclass(frozen=True)
class ColdCase:
    """A problem (``paper`` or ``map`` with its range) and a decision to time cold."""

    kind: str
    m: int
    controls: int
    horizon: int
    max_range: float | None = None

    def problem(self) -> Problem:
        if self.kind == "paper":
            return paper_problem(self.m, self.controls)
        return map_problem(self.m, self.controls, self.max_range)


def cold_child(side: str, case: ColdCase) -> dict:
    """In a fresh process: one timed first decision of ``side``; also how long imports took."""
    imports_s = time.perf_counter() - STARTED
    problem = case.problem()
    if side == "engine-jit":
        lookahead._AHEAD_OF_TIME_KERNELS = None  # as if no ahead-of-time build were installed
    if side == "naive":
        seconds, (indices, objective) = timed(naive_search, problem.belief, problem.problem, case.horizon)
        kernels = None
    else:
        backend = "numpy" if side == "engine-numpy" else "numba"
        seconds, (indices, objective, _) = timed(first_decision, problem, case.horizon, backend)
        kernels = compiled_kernels().__name__ if backend == "numba" else None
    return {
        "seconds": seconds,
        "indices": list(indices),
        "objective": objective,
        "imports_s": imports_s,
        "kernels": kernels,
        "numba_imported": "numba" in sys.modules,
    }


def run_cold_child(side: str, case: ColdCase) -> dict:
    command = [sys.executable, __file__, "--cold-child", side, json.dumps(case.__dict__)]
    done = subprocess.run(command, check=True, capture_output=True, text=True)
    return json.loads(done.stdout)


def cold_sweep(cases: list[ColdCase], runs: int, warm_rows: list[dict]) -> list[dict]:
    """Every side of every case timed cold in ``runs`` fresh processes each, in turns."""
    rows = []
    for case in cases:
        for side in COLD_SIDES:
            run_cold_child(side, case)  # fills numba's on-disk cache and the OS file cache
        results: dict[str, list[dict]] = {side: [] for side in COLD_SIDES}
        for _ in range(runs):
            for side in COLD_SIDES:
                results[side].append(run_cold_child(side, case))
        problem = case.problem()
        cold = {side: statistics.median(r["seconds"] for r in results[side]) for side in COLD_SIDES}
        naive, engine = results["naive"][-1], results["engine"][-1]
        warm = find(warm_rows, problem.label, case.controls, case.horizon) if warm_rows else None
        row = {
            "problem": problem.label,
            "m": case.m,
            "states": problem.belief.num_states,
            "controls": case.controls,
            "horizon": case.horizon,
            "runs": runs,
            **{f"{side.replace('-', '_')}_cold_s": cold[side] for side in COLD_SIDES},
            **{
                f"{side.replace('-', '_')}_cold_ratio": cold["naive"] / cold[side]
                for side in COLD_SIDES
                if side != "naive"
            },
            "naive_warm_s": None if warm is None else warm["baseline_s"],
            "engine_warm_s": None if warm is None else warm["engine_s"],
            "warm_ratio": None if warm is None else warm["ratio"],
            "kernels": engine["kernels"],
            "engine_imported_numba": any(r["numba_imported"] for r in results["engine"]),
            "imports_s": statistics.median(r["imports_s"] for side in COLD_SIDES for r in results[side]),
            "same_optimum": bool(
                naive["indices"] == engine["indices"]
                and abs(naive["objective"] - engine["objective"]) <= SAME_OPTIMUM * abs(naive["objective"])
            ),
        }
        rows.append(row)
        print(format_cold_row(row), flush=True)
    return rows


def optional(value: float | None, spec: str, unit: str = "") -> str:
    """``value`` formatted, or a dash when it was not measured."""
    return "—" if value is None else f"{value:{spec}}{unit}"


def format_cold_row(row: dict) -> str:
    warm = optional(row["warm_ratio"], ".1f", "×")
    return (
        f"{row['problem']:<20} {row['controls']:>2} {row['horizon']:>2} {row['naive_cold_s']:10.5f} "
        f"{row['engine_cold_s']:10.5f} {row['engine_cold_ratio']:9.1f}× {warm:>9} "
        f"{row['engine_jit_cold_ratio']:9.1f}× {row['engine_numpy_cold_ratio']:9.1f}× "
        f"{'yes' if row['same_optimum'] else 'NO':>5}"
    )


def format_row(row: dict) -> str:
    baseline = "skipped" if row["baseline_s"] is None else f"{row['baseline_s']:9.4f}"
    ratio = optional(row["ratio"], "8.1f", "×")
    same = {True: "yes", False: "NO", None: "—"}[row["same_optimum"]]
    return (
        f"{row['problem']:<20} {row['states']:>4} {row['controls']:>2} {row['horizon']:>2} "
        f"{row['nodes']:>8} {baseline:>10} {row['engine_s']:10.5f} {ratio:>10} "
        f"{row['peak_mb']:8.1f} {same:>5}"
    )


def find(rows: list[dict], problem: str, controls: int, horizon: int) -> dict:
    return next(
        r for r in rows if r["problem"] == problem and r["controls"] == controls and r["horizon"] == horizon
    )


RATIO_GOALS = {
    ("paper-7", 7, 5): (400, 300),
    ("paper-3", 7, 5): (300, 150),
    ("paper-7", 7, 1): (20, 5),
    ("map-50 (9 m range)", 3, 4): (100, 50),
}
"""(problem, |U|, N): the warm and the cold goal for the ratio naive / engine."""


def ratio_goals(rows: list[dict], column: str, cold: bool) -> list[dict]:
    """The goals of :data:`RATIO_GOALS`, warm or cold, met or not by ``column`` of ``rows``."""
    results = []
    for (problem, controls, horizon), targets in RATIO_GOALS.items():
        target = targets[cold]
        measured = find(rows, problem, controls, horizon)[column]
        results.append(
            {
                "goal": f"{'cold' if cold else 'warm'}: {problem}, |U|={controls}, N={horizon}: >= {target}x",
                "target": target,
                "measured": measured,
                "met": measured is not None and measured >= target,
            }
        )
    return results


def small_against_large_goal(row: dict) -> dict:
    """The per-node goal of :data:`SMALL_SEARCH`, met or not by ``row``."""
    return {
        "goal": (
            f"warm: {row['problem']}, |U|={row['controls']}: cost per node of N={row['small_horizon']} "
            f"<= {PER_NODE_GOAL}x that of N={row['large_horizon']}"
        ),
        "target": PER_NODE_GOAL,
        "measured": row["ratio"],
        "met": row["ratio"] <= PER_NODE_GOAL,
    }


def goals(rows: list[dict], per_node: dict) -> list[dict]:
    results = ratio_goals(rows, "ratio", cold=False)
    small = find(rows, "paper-7", 3, 4)
    for label in ("map-50 (9 m range)", "map-50"):
        large = find(rows, label, 3, 4)
        exponent = math.log(large["engine_s_per_node"] / small["engine_s_per_node"]) / math.log(
            large["states"] / small["states"]
        )
        results.append(
            {
                "goal": f"cost per node, m=7 -> {label}, |U|=3, N=4: exponent < 3",
                "target": 3.0,
                "measured": exponent,
                "met": exponent < 3.0,
            }
        )
    deep = find(rows, "paper-7", 7, 7)
    results.append(
        {
            "goal": "m=7, |U|=7, N=7 within the memory setting (MB)",
            "target": DEFAULT_MEMORY_MB,
            "measured": deep["peak_mb"],
            "met": deep["peak_mb"] <= DEFAULT_MEMORY_MB,
        }
    )
    results.append(small_against_large_goal(per_node))
    compared = [r for r in rows if r["same_optimum"] is not None]
    results.append(
        {
            "goal": "every compared case: the same optimum and sequence",
            "target": len(compared),
            "measured": sum(r["same_optimum"] for r in compared),
            "met": all(r["same_optimum"] for r in compared),
        }
    )
    return results


def closed_loop() -> dict:
    """Wall time of ``activeslam table1 --seeds 20`` (the closed loop users feel)."""
    started = time.perf_counter()
    subprocess.run(
        [sys.executable, "-m", "activeslam", "table1", "--seeds", "20", "--json"],
        check=True,
        capture_output=True,
    )
    return {"command": "activeslam table1 --seeds 20", "seconds": time.perf_counter() - started}


def markdown_cell(text: str) -> str:
    """``text`` with its pipes escaped, so that it stays one cell of a Markdown table."""
    return text.replace("|", "\\|")


def markdown(path: str) -> str:
    """The rows and goals of a JSON result as the Markdown tables of docs/performance.md."""
    result = json.loads(Path(path).read_text(encoding="utf-8"))
    lines = []
    if result["rows"]:
        lines += [
            "| problem | visible | n | U | N | nodes | naive s | engine s | ratio | peak MB | same optimum |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
    for r in result["rows"]:
        naive = r.get("skipped", "—") if r["baseline_s"] is None else f"{r['baseline_s']:.4g}"
        ratio = optional(r["ratio"], ".1f", "×")
        same = {True: "yes", False: "no", None: "—"}[r["same_optimum"]]
        lines.append(
            f"| {r['problem']} | {r['visible']} | {r['states']} | {r['controls']} | {r['horizon']} | "
            f"{r['nodes']} | {naive} | {r['engine_s']:.3g} | {ratio} | {r['peak_mb']:.1f} | {same} |"
        )
    if result.get("cold"):
        lines += [
            "",
            "| problem | U | N | naive s, cold / warm | engine s, cold / warm | cold ratio | warm ratio "
            "| cold, numba JIT | cold, numpy backend | same optimum |",
            "| --- | --- | --- | --- | --- | --- | --- | --- | --- | --- |",
        ]
        for r in result["cold"]:
            lines.append(
                f"| {r['problem']} | {r['controls']} | {r['horizon']} | "
                f"{r['naive_cold_s']:.3g} / {optional(r['naive_warm_s'], '.3g')} | "
                f"{r['engine_cold_s']:.3g} / {optional(r['engine_warm_s'], '.3g')} | "
                f"{r['engine_cold_ratio']:.1f}× | {optional(r['warm_ratio'], '.1f', '×')} | "
                f"{r['engine_jit_cold_ratio']:.1f}× | {r['engine_numpy_cold_ratio']:.1f}× | "
                f"{'yes' if r['same_optimum'] else 'no'} |"
            )
    if result.get("small_against_large"):
        r = result["small_against_large"]
        lines += [
            "",
            "| problem | U | N | nodes | µs per node, CPU / wall | against the large search, CPU / wall |",
            "| --- | --- | --- | --- | --- | --- |",
            f"| {r['problem']} | {r['controls']} | {r['small_horizon']} | {r['small_nodes']} | "
            f"{r['small_s_per_node'] * 1e6:.2f} / {r['small_wall_s_per_node'] * 1e6:.2f} | "
            f"{r['ratio']:.2f} / {r['wall_ratio']:.2f} |",
            f"| {r['problem']} | {r['controls']} | {r['large_horizon']} | {r['large_nodes']} | "
            f"{r['large_s_per_node'] * 1e6:.2f} / {r['large_wall_s_per_node'] * 1e6:.2f} | 1 |",
        ]
    if result.get("goals"):
        lines += ["", "| goal | measured | met |", "| --- | --- | --- |"]
        lines += [
            f"| {markdown_cell(g['goal'])} | {g['measured']:.3g} | {'yes' if g['met'] else 'no'} |"
            for g in result["goals"]
        ]
    return "\n".join(lines)


def cold_cases(scope: str) -> list[ColdCase]:
    """The decisions timed cold: every cold goal's (:data:`RATIO_GOALS`), and (in full) N = 1 … 5
    at m = 7, |U| = 7."""
    if scope == "quick":
        return [ColdCase("paper", 7, 7, horizon) for horizon in (1, 2, 3)]
    return [
        *(ColdCase("paper", 7, 7, horizon) for horizon in ((1, 5) if scope == "goals" else (1, 2, 3, 4, 5))),
        ColdCase("paper", 3, 7, 5),
        ColdCase("map", 50, 3, 4, 9.0),
    ]


def warm_cases(scope: str) -> list[tuple[Problem, list[int]]]:
    """The decisions timed warm: in full every problem at N = 1 … 6 (and 7 on paper-7);
    with ``goals`` only those the goals read."""
    if scope == "goals":
        return [
            (paper_problem(7, 7), [1, 3, 5, 7]),
            (paper_problem(3, 7), [3, 5]),  # N = 3 for the estimate that sets N = 5's repetitions
            (paper_problem(7, 3), [4]),
            (map_problem(50, 3, 9.0), [4]),
            (map_problem(50, 3, None), [4]),
        ]
    quick = scope == "quick"
    horizons = [1, 2, 3] if quick else [1, 2, 3, 4, 5, 6]
    cases: list[tuple[Problem, list[int]]] = []
    for controls in (3, 7):
        cases.append((paper_problem(3, controls), horizons))
        cases.append((paper_problem(7, controls), horizons + ([] if quick else [7])))
        cases.append((map_problem(20, controls, 9.0), horizons))
        cases.append((map_problem(50, controls, 9.0), horizons))
    cases.append((map_problem(50, 3, None), [4] if not quick else [2]))
    return cases


def measure_all(args: argparse.Namespace, scope: str, result: dict) -> None:
    """The warm table (unless ``--cold-only``), the small search against the large, the cold
    table and the goals, into ``result``."""
    if not args.cold_only:
        print(
            f"{'problem':<20} {'n':>4} {'U':>2} {'N':>2} {'nodes':>8} {'naive s':>10} {'engine s':>10} "
            f"{'ratio':>10} {'peak MB':>8} {'same':>5}"
        )
        result["rows"] = sweep(warm_cases(scope), args.repeats)
        result["small_against_large"] = small_against_large()
        print(
            "\ncost per node, small search against large, interleaved: "
            + format_small_against_large(result["small_against_large"])
        )
    print(f"\nfirst decision of a fresh process (medians of {args.cold_runs} processes per side)")
    print(
        f"{'problem':<20} {'U':>2} {'N':>2} {'naive s':>10} {'engine s':>10} {'cold':>10} {'warm':>9} "
        f"{'numba JIT':>10} {'numpy':>10} {'same':>5}"
    )
    result["cold"] = cold_sweep(cold_cases(scope), args.cold_runs, result["rows"])
    if not args.quick:
        result["goals"] = ratio_goals(result["cold"], "engine_cold_ratio", cold=True)
        if result["rows"]:
            result["goals"] = goals(result["rows"], result["small_against_large"]) + result["goals"]
        print()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--json", metavar="FILE", help="write the rows and goals as JSON")
    parser.add_argument("--quick", action="store_true", help="fewer cases (a smoke run)")
    parser.add_argument("--goals", action="store_true", help="only the cases the goals read")
    parser.add_argument("--repeats", type=int, default=5, help="repetitions of fast cases (default 5)")
    parser.add_argument("--cold-runs", type=int, default=5, help="fresh processes per cold side (default 5)")
    parser.add_argument("--cold-only", action="store_true", help="only the cold table (no warm ratios)")
    parser.add_argument(
        "--per-node-only",
        action="store_true",
        help="only the small search's cost per node against the large's",
    )
    parser.add_argument("--closed-loop", action="store_true", help="also time activeslam table1 --seeds 20")
    parser.add_argument("--markdown", metavar="FILE", help="print a JSON result as Markdown tables, and stop")
    parser.add_argument("--cold-child", nargs=2, metavar=("SIDE", "CASE"), help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.cold_child:
        side, case = args.cold_child
        print(json.dumps(cold_child(side, ColdCase(**json.loads(case)))))
        return
    if args.markdown:
        print(markdown(args.markdown))
        return
    scope = "quick" if args.quick else "goals" if args.goals else "full"
    result: dict = {
        "backend": "numba",
        "kernels": compiled_kernels().__name__,
        "cores": os.cpu_count(),
        "load_average_at_start": os.getloadavg(),
        "rows": [],
    }
    print(f"engine backend: numba, kernels {result['kernels']}; medians of interleaved repetitions")
    if args.per_node_only:
        result["small_against_large"] = small_against_large()
        result["goals"] = [small_against_large_goal(result["small_against_large"])]
        print(
            "cost per node, small search against large: "
            + format_small_against_large(result["small_against_large"])
        )
    else:
        measure_all(args, scope, result)
    for goal in result.get("goals", []):
        print(f"{'met ' if goal['met'] else 'MISS'}  {goal['goal']}: measured {goal['measured']:.3g}")
    if args.closed_loop:
        result["closed_loop"] = closed_loop()
        print(f"\n{result['closed_loop']['command']}: {result['closed_loop']['seconds']:.1f} s")
    result["load_average_at_end"] = os.getloadavg()  # the machine is shared: how busy it was
    print(
        f"\nload average (1, 5, 15 min) at start {result['load_average_at_start']}, at end {os.getloadavg()}"
    )
    if args.json:
        Path(args.json).write_text(json.dumps(result, indent=2), encoding="utf-8")


if __name__ == "__main__":
    main()
