"""Monte Carlo experiments: Table I of the paper (Sim 0 circular, 1 greedy, 2 MPC).

Every planner runs on the same seeds (common random numbers), so planners are compared
pair by pair. Runs are independent and go through any ``concurrent.futures.Executor``.
"""

from __future__ import annotations

import os
import time
from collections.abc import Iterable, Sequence
from concurrent.futures import Executor, ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats
from tqdm.auto import tqdm

from .errors import ConfigurationError
from .registry import get_planner
from .scenario import load_scenario
from .simulate import Run, simulate

MPC_HORIZON = 3
"""``N0`` of Sim 2: the paper's MPC over a 500-step horizon cannot search ``U^500``
exhaustively, so Table I runs the §V.D hybrid (receding ``N0``, then shrinking)."""


@dataclass(frozen=True)
class Table1Scenario:
    """One half of Table I: a built-in scenario and the circle used as its Sim 0 path."""

    name: str
    circular_index: int
    """Row of ``U`` the circular baseline applies: the smallest left turn of the set."""


TABLE1_SCENARIOS = (Table1Scenario("paper-3", 2), Table1Scenario("paper-7", 4))

PAPER_TABLE1: dict[tuple[int, int, int], float] = {
    (0, 50, 3): 0.0325, (0, 500, 3): 0.0047, (0, 50, 7): 0.0197, (0, 500, 7): 0.0016,
    (1, 50, 3): 0.0232, (1, 500, 3): 0.0024, (1, 50, 7): 0.0210, (1, 500, 7): 0.0014,
    (2, 50, 3): 0.0225, (2, 500, 3): 0.0023, (2, 50, 7): 0.0181, (2, 500, 7): 0.0013,
}  # fmt: skip
"""The paper's Table I, keyed by (Sim, Loop, Mrk), for comparison only."""


@dataclass(frozen=True)
class RunSpec:
    """Everything that fixes one run: it is all a worker needs."""

    scenario: str
    planner: str
    options: tuple[tuple[str, Any], ...]
    steps: int
    seed: int
    sim: int = -1
    """Table I's Sim number, or −1 outside Table I."""


@dataclass(frozen=True)
class RunSummary:
    """What an experiment keeps of a run."""

    spec: RunSpec
    final_trace_per_state: float
    trace_per_state: list[float]
    median_decision_seconds: float


def run_spec(spec: RunSpec) -> RunSummary:
    """Run one spec (top-level, so process pools can send it to workers)."""
    run = full_run(spec)
    return RunSummary(
        spec=spec,
        final_trace_per_state=run.final_trace_per_state,
        trace_per_state=(run.trace / run.states).tolist(),
        median_decision_seconds=float(np.median(run.planning_seconds)),
    )


def full_run(spec: RunSpec) -> Run:
    """The whole :class:`~activeslam.simulate.Run` of a spec (for figures)."""
    scenario = load_scenario(spec.scenario)
    planner = get_planner(spec.planner, **dict(spec.options))
    return simulate(scenario, planner, steps=spec.steps, seed=spec.seed)


def run_all(
    specs: Sequence[RunSpec],
    *,
    executor: Executor | None = None,
    workers: int | None = None,
    progress: bool = False,
) -> list[RunSummary]:
    """Every spec run, in the order given. ``executor`` defaults to a process pool of
    ``workers`` (default: the CPU count); ``workers=1`` runs in this process."""
    bar = tqdm(total=len(specs), desc="runs", unit="run", disable=not progress)
    try:
        if executor is None and (workers or os.cpu_count() or 1) <= 1:
            results = []
            for spec in specs:
                results.append(run_spec(spec))
                bar.update()
            return results
        own = executor is None
        pool = executor if executor is not None else ProcessPoolExecutor(max_workers=workers)
        try:
            futures = {pool.submit(run_spec, spec): index for index, spec in enumerate(specs)}
            done: dict[int, RunSummary] = {}
            for future in as_completed(futures):
                done[futures[future]] = future.result()
                bar.update()
            return [done[index] for index in range(len(specs))]
        finally:
            if own:
                pool.shutdown()
    finally:
        bar.close()


def mean_ci(values: Sequence[float], confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and two-sided Student-t confidence interval; the interval is NaN for one value."""
    data = np.asarray(values, dtype=float)
    mean = float(data.mean())
    if data.size < 2:
        return mean, float("nan"), float("nan")
    half = float(stats.t.ppf(0.5 + confidence / 2, data.size - 1) * data.std(ddof=1) / np.sqrt(data.size))
    return mean, mean - half, mean + half


@dataclass(frozen=True)
class Cell:
    """One cell of Table I."""

    sim: int
    planner: str
    scenario: str
    steps: int
    landmarks: int
    controls: int | None
    values: list[float] = field(repr=False)

    def row(self) -> dict[str, Any]:
        """The JSON row of the cell."""
        mean, low, high = mean_ci(self.values)
        return {
            "sim": self.sim,
            "planner": self.planner,
            "scenario": self.scenario,
            "steps": self.steps,
            "landmarks": self.landmarks,
            "controls": self.controls,
            "mean": mean,
            "ci95": [low, high],
            "seeds": len(self.values),
            "paper": PAPER_TABLE1.get((self.sim, self.steps, self.landmarks)),
        }


def paired(name: str, better: Sequence[float], baseline: Sequence[float]) -> dict[str, Any]:
    """Paired comparison on common seeds: how often and by how much ``better`` wins."""
    a, b = np.asarray(better), np.asarray(baseline)
    mean, low, high = mean_ci(a - b)
    return {
        "comparison": name,
        "win_rate": float(np.mean(a < b)),
        "mean_difference": mean,
        "ci95": [low, high],
        "mean_relative_difference": float(np.mean((a - b) / b)),
    }


@dataclass(frozen=True)
class Table1:
    """Table I and the runs behind it."""

    cells: list[Cell]
    summaries: list[RunSummary]
    seconds: float

    def cell(self, sim: int, scenario: str, steps: int) -> Cell:
        """The cell of one Sim, scenario and run length."""
        return next(c for c in self.cells if (c.sim, c.scenario, c.steps) == (sim, scenario, steps))

    def comparisons(self) -> list[dict[str, Any]]:
        """Paired statistics per scenario and run length: MPC vs greedy, each vs circular."""
        rows = []
        for scenario, steps in dict.fromkeys((c.scenario, c.steps) for c in self.cells):
            values = {sim: self.cell(sim, scenario, steps).values for sim in (0, 1, 2)}
            for name, better, baseline in (
                ("mpc vs greedy", 2, 1),
                ("greedy vs circular", 1, 0),
                ("mpc vs circular", 2, 0),
            ):
                rows.append(
                    {"scenario": scenario, "steps": steps, **paired(name, values[better], values[baseline])}
                )
        return rows

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``activeslam table1 --json``."""
        return {
            "metric": "trace(P)/M at the last step",
            "mpc_horizon": MPC_HORIZON,
            "rows": [c.row() for c in self.cells],
            "paired": self.comparisons(),
            "seconds": self.seconds,
        }


def table1_specs(seeds: Iterable[int], steps: Sequence[int]) -> list[RunSpec]:
    """The runs of Table I: 3 planners × 2 scenarios × run lengths × seeds."""
    specs: list[RunSpec] = []
    for scenario in TABLE1_SCENARIOS:
        planners: list[tuple[int, str, dict[str, Any]]] = [
            (0, "circular", {"index": scenario.circular_index}),
            (1, "greedy", {}),
            (2, "hybrid", {"horizon": MPC_HORIZON}),
        ]
        for length in steps:
            for sim, name, options in planners:
                specs.extend(
                    RunSpec(scenario.name, name, tuple(sorted(options.items())), length, seed, sim)
                    for seed in seeds
                )
    return specs


def table1(
    *,
    seeds: int = 20,
    steps: Sequence[int] = (50, 500),
    executor: Executor | None = None,
    workers: int | None = None,
    progress: bool = False,
) -> Table1:
    """Run Table I with seeds ``0 … seeds − 1`` for every planner."""
    if isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 2:
        raise ConfigurationError(f"seeds must be an integer of at least 2 (for a CI), got {seeds!r}")
    if not steps or any(isinstance(s, bool) or not isinstance(s, int) or s < 1 for s in steps):
        raise ConfigurationError(f"steps must be positive integers, got {list(steps)!r}")
    started = time.perf_counter()
    specs = table1_specs(range(seeds), steps)
    summaries = run_all(specs, executor=executor, workers=workers, progress=progress)
    grouped: dict[tuple[int, str, int], list[float]] = {}
    for summary in summaries:
        key = (summary.spec.sim, summary.spec.scenario, summary.spec.steps)
        grouped.setdefault(key, []).append(summary.final_trace_per_state)
    cells = []
    for (sim, scenario_name, length), values in grouped.items():
        scenario = load_scenario(scenario_name)
        controls = None if sim == 0 else int(scenario.controls.shape[0])
        planner = next(s.spec.planner for s in summaries if s.spec.sim == sim)
        cells.append(Cell(sim, planner, scenario_name, length, scenario.num_landmarks, controls, values))
    return Table1(cells, summaries, time.perf_counter() - started)


def format_table1(table: Table1) -> str:
    """Table I in the paper's layout, with 95 % intervals and the paper's values."""
    halves = [[c for c in table.cells if c.scenario == s.name] for s in TABLE1_SCENARIOS]
    seeds = len(table.cells[0].values)

    def text(cell: Cell) -> str:
        mean, low, high = mean_ci(cell.values)
        paper = PAPER_TABLE1.get((cell.sim, cell.steps, cell.landmarks))
        ctr = "NA" if cell.controls is None else str(cell.controls)
        return (
            f"{cell.steps:>4}  {cell.landmarks:>3}  {ctr:>3}  {mean:.5f} [{low:.5f}, {high:.5f}]"
            f"  ({'—' if paper is None else f'{paper:.4f}'})"
        )

    header = "Loop  Mrk  Ctr  Result mean [95 % CI]          (paper)"
    lines = [
        f"Table I: trace(P)/M at the end of the run, {seeds} seeds per cell (same seeds for all);",
        f"Sim 0 = circular, 1 = greedy, 2 = MPC (hybrid, N0 = {MPC_HORIZON}).",
        "",
        f"Sim  {header}  |  {header}",
    ]
    left = sorted(halves[0], key=lambda c: (c.sim, c.steps))
    right = sorted(halves[1], key=lambda c: (c.sim, c.steps))
    for a, b in zip(left, right, strict=True):
        lines.append(f"{a.sim:>3}  {text(a)}  |  {text(b)}")
    lines += ["", "Paired on common seeds (a vs b: a wins when its trace(P)/M is lower):"]
    for row in table.comparisons():
        low, high = row["ci95"]
        lines.append(
            f"  {row['scenario']:<8} {row['steps']:>4} steps  {row['comparison']:<19} wins "
            f"{100 * row['win_rate']:5.1f} %, mean difference {row['mean_difference']:+.2e} "
            f"[{low:+.2e}, {high:+.2e}] ({100 * row['mean_relative_difference']:+.1f} %)"
        )
    lines.append(f"\n{len(table.summaries)} runs in {table.seconds:.1f} s")
    return "\n".join(lines)


def figure_specs(table: Table1, steps: int, seed: int = 0) -> dict[tuple[str, int], RunSpec]:
    """Specs of the runs drawn in Fig. 1: one seed, each scenario and Sim."""
    return {
        (s.spec.scenario, s.spec.sim): s.spec
        for s in table.summaries
        if s.spec.steps == steps and s.spec.seed == seed
    }


def trace_histories(table: Table1, steps: int) -> dict[tuple[str, int], np.ndarray]:
    """``(seeds, steps + 1)`` trace(P)/M histories by scenario and Sim."""
    found: dict[tuple[str, int], list[list[float]]] = {}
    for s in table.summaries:
        if s.spec.steps == steps:
            found.setdefault((s.spec.scenario, s.spec.sim), []).append(s.trace_per_state)
    return {key: np.array(value) for key, value in found.items()}


SIM_NAMES = {0: "Sim 0: circular", 1: "Sim 1: greedy", 2: f"Sim 2: MPC (hybrid, N0 = {MPC_HORIZON})"}
