"""Table I of the paper (Sim 0 circular, 1 greedy, 2 MPC) as a built-in sweep plus report.

Table I is the built-in sweep ``table1`` (``activeslam/sweeps/table1.toml``): every
planner runs on the same seeds (common random numbers), so planners are compared pair by
pair. The built-in sweep ``table1-all-cells`` is Table I in the regime where every one of
the paper's orderings appears (``activeslam table1 --sweep table1-all-cells``). Either runs
like any sweep, over a process pool or a Dask cluster, into a results store (in memory
unless one is given, so a stored Table I resumes), and the table is built from the stored
runs. The run-level API lives in :mod:`activeslam.runs`, the executor loop in
:mod:`activeslam.executors` and the statistics in :mod:`activeslam.report`; the names below
are re-exported for convenience.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from concurrent.futures import Executor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .errors import ConfigurationError, SweepError
from .executors import run_all, run_sweep, summaries_or_error
from .files import read_toml
from .registry import Registry
from .report import group_outcomes, mean_ci, paired
from .runs import RunSpec, RunSummary, full_run, planner_label, run_spec
from .store import ResultStore
from .sweepfile import Sweep, sweep_from_tables

__all__ = [
    "PAPER_TABLE1",
    "Cell",
    "RunSpec",
    "RunSummary",
    "Table1",
    "figure_specs",
    "format_table1",
    "full_run",
    "mean_ci",
    "paired",
    "run_all",
    "run_spec",
    "table1",
    "table1_sweep",
    "trace_histories",
]

PAPER_TABLE1: dict[tuple[int, int, int], float] = {
    (0, 50, 3): 0.0325, (0, 500, 3): 0.0047, (0, 50, 7): 0.0197, (0, 500, 7): 0.0016,
    (1, 50, 3): 0.0232, (1, 500, 3): 0.0024, (1, 50, 7): 0.0210, (1, 500, 7): 0.0014,
    (2, 50, 3): 0.0225, (2, 500, 3): 0.0023, (2, 50, 7): 0.0181, (2, 500, 7): 0.0013,
}  # fmt: skip
"""The paper's Table I, keyed by (Sim, Loop, Mrk), for comparison only."""


TABLE1_SWEEP = "table1"
"""The built-in sweep ``activeslam table1`` runs unless told another (``--sweep``)."""


def table1_sweep(
    seeds: int | None = 20,
    steps: Sequence[int] | None = (50, 500),
    *,
    sweep: str | Path = TABLE1_SWEEP,
    registry: Registry | None = None,
) -> Sweep:
    """The Table I sweep ``sweep`` (a built-in name or a sweep file) with seeds
    ``0 … seeds − 1`` and run lengths ``steps``; ``None`` keeps the sweep's own.

    A Table I sweep has three planners in each grid (Sims 0, 1, 2: circular, greedy, MPC)
    and two scenarios, the table's two halves: the built-in ``table1`` and
    ``table1-all-cells`` are.

    Raises :class:`ConfigurationError` for fewer than 2 seeds (no interval), a run length
    that is not a positive integer, or a sweep not shaped like Table I.
    """
    if seeds is not None and (isinstance(seeds, bool) or not isinstance(seeds, int) or seeds < 2):
        raise ConfigurationError(f"seeds must be an integer of at least 2 (for a CI), got {seeds!r}")
    if steps is not None and (
        not steps or any(isinstance(s, bool) or not isinstance(s, int) or s < 1 for s in steps)
    ):
        raise ConfigurationError(f"steps must be positive integers, got {list(steps)!r}")
    document = read_toml(sweep, folder="sweeps", kind="sweep", error=SweepError)
    tables = dict(document.tables)
    if seeds is not None:
        tables["seeds"] = seeds
    if steps is not None:
        tables["steps"] = list(steps)
    built = sweep_from_tables(
        tables, source=document.source, name=document.name, folder=document.folder, registry=registry
    )
    check_table1_shape(built)
    return built


def check_table1_shape(sweep: Sweep) -> None:
    """:class:`ConfigurationError` unless every grid of ``sweep`` has three planners (Sims
    0, 1, 2) and its runs cover two scenarios (the table's halves) with two seeds or more."""
    for i, planners in enumerate(sweep.grid_planners):
        if len(planners) != 3:
            raise ConfigurationError(
                f"{sweep.source}: grid[{i}] has {len(planners)} planners; a Table I sweep has three "
                "in each grid (Sim 0, 1, 2: circular, greedy, MPC)"
            )
    scenarios = sorted({spec.scenario for spec in sweep.runs})
    if len(scenarios) != 2:
        raise ConfigurationError(
            f"{sweep.source}: a Table I sweep has two scenarios (the table's two halves), "
            f"got {len(scenarios)}: {', '.join(scenarios)}"
        )
    seeds = {spec.seed for spec in sweep.runs}
    if len(seeds) < 2:
        raise ConfigurationError(f"{sweep.source}: a Table I sweep needs 2 seeds or more (for a CI)")


@dataclass(frozen=True)
class Cell:
    """One cell of Table I."""

    sim: int
    """The Sim number: 0 circular, 1 greedy, 2 MPC."""
    planner: str
    """The planner's label with its options."""
    scenario: str
    """The scenario's name."""
    steps: int
    """The run length."""
    landmarks: int
    """The scenario's number of landmarks, Table I's ``m``."""
    controls: int | None
    """``|U|``, the size of the control set (``None`` for the circle, which uses one)."""
    values: list[float] = field(repr=False)
    """trace(P)/M at the last step of each seed's run, in seed order."""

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


def sim_numbers(sweep: Sweep) -> dict[str, int]:
    """Table I's Sim number of each planner of ``sweep``: its place in its grid's list
    (by :func:`~activeslam.runs.planner_label`)."""
    return {label: sim for planners in sweep.grid_planners for sim, label in enumerate(planners)}


def sim_labels(sweep: Sweep) -> dict[int, str]:
    """What each Sim is called: the sweep file's label of its planners, else their name."""
    found: dict[int, set[str]] = {}
    for planners in sweep.grid_planners:
        for sim, label in enumerate(planners):
            found.setdefault(sim, set()).add(sweep.labels.get(label, label.split("(")[0]))
    return {sim: " / ".join(sorted(names)) for sim, names in found.items()}


@dataclass(frozen=True)
class Table1:
    """Table I and the runs behind it."""

    cells: list[Cell]
    """One per Sim, scenario and run length."""
    summaries: list[RunSummary]
    """Every run of the table."""
    seconds: float
    """Wall-clock time of :func:`table1`."""
    sims: dict[str, int]
    """The Sim number of each planner (by its label with options)."""
    labels: dict[int, str]
    """What each Sim is called (Sim 0, 1, 2: circular, greedy, MPC in the paper)."""
    sweep: str = TABLE1_SWEEP
    """The name of the sweep behind the table."""

    def sim_of(self, summary: RunSummary) -> int:
        """The Sim whose planner made ``summary``."""
        return self.sims[planner_label(summary.spec.planner, summary.spec.options)]

    @property
    def sim_names(self) -> dict[int, str]:
        """Legend names of the Sims, with the planner behind each."""
        planners = {self.sim_of(s): s.spec for s in self.summaries}
        return {
            sim: f"Sim {sim}: {self.labels[sim]}"
            + ("" if self.labels[sim] == spec.planner else f" ({planner_label(spec.planner, spec.options)})")
            for sim, spec in sorted(planners.items())
        }

    def cell(self, sim: int, scenario: str, steps: int) -> Cell:
        """The cell of one Sim, scenario and run length."""
        return next(c for c in self.cells if (c.sim, c.scenario, c.steps) == (sim, scenario, steps))

    def comparisons(self) -> list[dict[str, Any]]:
        """Paired statistics per scenario and run length: MPC vs greedy, each vs circular,
        with the mean per-seed ratio ``a / b`` and its 95 % interval (below 1: ``a`` wins)."""
        rows = []
        for scenario, steps in dict.fromkeys((c.scenario, c.steps) for c in self.cells):
            values = {sim: self.cell(sim, scenario, steps).values for sim in sorted(self.labels)}
            for better, baseline in ((2, 1), (1, 0), (2, 0)):
                name = f"{self.labels[better]} vs {self.labels[baseline]}"
                ratio, low, high = mean_ci(
                    [a / b for a, b in zip(values[better], values[baseline], strict=True)]
                )
                rows.append(
                    {
                        "scenario": scenario,
                        "steps": steps,
                        **paired(name, values[better], values[baseline]),
                        "mean_ratio": ratio,
                        "ratio_ci95": [low, high],
                    }
                )
        return rows

    def falls(self) -> list[dict[str, Any]]:
        """How many times each Sim's mean trace(P)/M falls from the shortest run length to
        the longest, per scenario, with the paper's fall where it has both cells (none for
        a table of one run length)."""
        shortest, longest = min(c.steps for c in self.cells), max(c.steps for c in self.cells)
        if shortest == longest:
            return []
        rows = []
        for short in (c for c in self.cells if c.steps == shortest):
            long = self.cell(short.sim, short.scenario, longest)
            first, last = (PAPER_TABLE1.get((short.sim, n, short.landmarks)) for n in (shortest, longest))
            rows.append(
                {
                    "scenario": short.scenario,
                    "sim": short.sim,
                    "from_steps": shortest,
                    "to_steps": longest,
                    "fall": float(np.mean(short.values) / np.mean(long.values)),
                    "paper": None if first is None or last is None else first / last,
                }
            )
        return rows

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``activeslam table1 --json``."""
        return {
            "sweep": self.sweep,
            "metric": "trace(P)/M at the last step",
            "sims": {str(sim): name for sim, name in self.sim_names.items()},
            "rows": [c.row() for c in self.cells],
            "paired": self.comparisons(),
            "falls": self.falls(),
            "seconds": self.seconds,
        }


def table1(
    *,
    seeds: int | None = 20,
    steps: Sequence[int] | None = (50, 500),
    sweep: str | Path = TABLE1_SWEEP,
    executor: Executor | None = None,
    workers: int | None = None,
    progress: bool = False,
    store: ResultStore | None = None,
    registry: Registry | None = None,
    timeout: float | None = None,
    in_process: bool = False,
) -> Table1:
    """Run Table I with seeds ``0 … seeds − 1`` for every planner: the ``table1`` sweep (or
    ``sweep``) into ``store`` (default: one in memory), skipping the runs it holds, then the
    table.

    Parameters
    ----------
    seeds
        Seeds per cell, at least 2 (for a confidence interval); ``None``: the sweep's own.
    steps
        The run lengths, Table I's columns; ``None``: the sweep's own.
    sweep
        The Table I sweep, a built-in name or a sweep file (see :func:`table1_sweep`):
        ``table1``, or ``table1-all-cells``, the regime where every cell of the paper's
        table appears.
    executor
        Where the runs run (a process pool, a Dask client's executor); default: a local
        pool of ``workers`` processes (see :func:`activeslam.executors.execute`).
    workers
        Worker processes of the default pool.
    progress
        Show a progress bar over the runs.
    store
        A results store to keep the runs in and resume from (default: one in memory).
    registry
        Checks the sweep and reads its scenarios (the runs themselves build the default
        registry in their worker processes).
    timeout
        Seconds one run may take (default: no limit); see :func:`activeslam.executors.execute`.
    in_process
        Run in this process, for debugging; see :func:`activeslam.executors.execute`.

    Returns
    -------
    Table1
        trace(P)/M of every run, by Sim, scenario and run length, with the time taken.

    Raises
    ------
    ConfigurationError
        If ``seeds``, ``steps`` or ``sweep`` is not valid.
    ActiveSlamError
        If any run failed; the message names how many and the first failure.
    """
    built = table1_sweep(seeds, steps, sweep=sweep, registry=registry)
    started = time.perf_counter()
    own = store is None
    target = ResultStore(":memory:") if store is None else store
    try:
        run_sweep(
            built,
            target,
            executor=executor,
            workers=workers,
            progress=progress,
            timeout=timeout,
            in_process=in_process,
        )
        outcomes = target.outcomes(spec.key for spec in built.runs)
    finally:
        if own:
            target.close()
    summaries = summaries_or_error(outcomes, "Table I")
    table = Table1([], summaries, 0.0, sim_numbers(built), sim_labels(built), built.name)
    cells = []
    for group in group_outcomes(summaries):
        scenario = group.summaries[0].spec.load_scenario(registry)
        sim = table.sim_of(group.summaries[0])
        controls = None if sim == 0 else int(scenario.controls.shape[0])
        ordered = sorted(group.summaries, key=lambda s: s.spec.seed)
        values = [s.final_trace_per_state for s in ordered]
        cells.append(
            Cell(sim, group.name, group.scenario, group.steps, scenario.num_landmarks, controls, values)
        )
    return replace(table, cells=cells, seconds=time.perf_counter() - started)


def format_table1(table: Table1) -> str:
    """Table I in the paper's layout, with 95 % intervals and the paper's values."""
    halves = [
        [c for c in table.cells if c.scenario == s] for s in dict.fromkeys(c.scenario for c in table.cells)
    ]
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
        f"Table I (sweep {table.sweep}): trace(P)/M at the end of the run, {seeds} seeds per cell "
        "(same seeds for all);",
        "; ".join(table.sim_names.values()) + ".",
        "",
        f"Sim  {header}  |  {header}",
    ]
    left = sorted(halves[0], key=lambda c: (c.sim, c.steps))
    right = sorted(halves[1], key=lambda c: (c.sim, c.steps))
    for a, b in zip(left, right, strict=True):
        lines.append(f"{a.sim:>3}  {text(a)}  |  {text(b)}")
    lines += ["", "Paired on common seeds (a vs b: a wins when its trace(P)/M is lower; ratio a/b per seed):"]
    for row in table.comparisons():
        low, high = row["ci95"]
        ratio_low, ratio_high = row["ratio_ci95"]
        lines.append(
            f"  {row['scenario']:<8} {row['steps']:>4} steps  {row['comparison']:<19} wins "
            f"{100 * row['win_rate']:5.1f} %, ratio {row['mean_ratio']:.3f} "
            f"[{ratio_low:.3f}, {ratio_high:.3f}], mean difference {row['mean_difference']:+.2e} "
            f"[{low:+.2e}, {high:+.2e}]"
        )
    falls = table.falls()
    if falls:
        lines += [
            "",
            f"The mean falls from {falls[0]['from_steps']} to {falls[0]['to_steps']} steps by "
            "(the paper's in parentheses):",
        ]
    for scenario in dict.fromkeys(row["scenario"] for row in falls):
        lines.append(
            f"  {scenario:<8} "
            + ", ".join(
                f"{table.labels[row['sim']]} {row['fall']:.1f}×"
                + ("" if row["paper"] is None else f" ({row['paper']:.1f}×)")
                for row in falls
                if row["scenario"] == scenario
            )
        )
    lines.append(f"\n{len(table.summaries)} runs in {table.seconds:.1f} s")
    return "\n".join(lines)


def figure_specs(table: Table1, steps: int, seed: int | None = None) -> dict[tuple[str, int], RunSpec]:
    """Specs of the runs drawn in Fig. 1: one seed (default the table's first), each
    scenario and Sim."""
    drawn = min(s.spec.seed for s in table.summaries) if seed is None else seed
    return {
        (s.spec.scenario, table.sim_of(s)): s.spec
        for s in table.summaries
        if s.spec.steps == steps and s.spec.seed == drawn
    }


def trace_histories(table: Table1, steps: int) -> dict[tuple[str, int], np.ndarray]:
    """``(seeds, steps + 1)`` trace(P)/M histories by scenario and Sim, seeds in order."""
    found: dict[tuple[str, int], list[list[float]]] = {}
    for s in sorted(table.summaries, key=lambda s: s.spec.seed):
        if s.spec.steps == steps:
            found.setdefault((s.spec.scenario, table.sim_of(s)), []).append(s.trace_per_state)
    return {key: np.array(value) for key, value in sorted(found.items())}
