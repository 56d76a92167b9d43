"""Sweep files: grids of runs from a TOML file, checked whole before anything runs.

A sweep file lists scenarios, planners (with options), objectives, run lengths and seeds,
as one grid or as several ``[[grid]]`` tables whose runs add up; see ``docs/studies.md``.
Every error names the file and the field. Running a sweep is :mod:`activeslam.executors`.
"""

from __future__ import annotations

from collections.abc import Iterable, Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import Any

from .errors import ConfigurationError, ScenarioError, SweepError
from .files import builtin_names, read_builtin, read_toml
from .options import Option
from .planning import Planner, ProblemCheckingPlanner, RunCheckingPlanner
from .registry import DEFAULT_OBJECTIVE, Registry, default_registry
from .runs import OWN_METRIC, WORLD_METRICS, RunSpec, canonical_json, planner_label
from .scenario import RUN_STEPS, Scenario, load_scenario, with_filter_update

GRID_KEYS = {"scenarios", "planners", "objectives", "steps", "seeds", "regret_horizon", "filter_update"}
TOP_KEYS = GRID_KEYS | {"name", "grid", "report", "keep_paths", "timeout"}
REPORT_KEYS = {"baseline", "metric"}
PLANNER_KEYS = {"name", "options", "label"}
MAX_SEEDS = 1_000_000
"""Most seeds of one grid."""
MAX_SEED = 2**63 - 1
"""The largest seed: a results store keeps seeds as SQLite integers (64-bit, signed)."""
SEED = Option("integer", 0, "A run's seed.", minimum=0, maximum=MAX_SEED, name="seed")
"""A seed, declared once: each of a sweep file's ``seeds`` and the command line's ``--seed``."""
SEED_COUNT = Option("integer", 1, "How many seeds.", minimum=1, maximum=MAX_SEEDS, name="count")
"""How many seeds one grid (a sweep file's ``seeds``) or one study (``nees --runs``,
``table1 --seeds``) runs."""
MAX_RUN_TIMEOUT = 1e6
"""The longest time limit of one run [s], about 11.6 days: the pool waits on its workers
with a timeout in milliseconds that the operating system holds in 32 bits (2³¹ ms is
about 24.9 days)."""
RUN_TIMEOUT = Option(
    "number",
    None,
    "Seconds one run may take.",
    positive=True,
    maximum=MAX_RUN_TIMEOUT,
    name="timeout",
)
"""A sweep file's ``timeout`` and ``--run-timeout``, declared once."""


@dataclass(frozen=True, eq=False)
class Sweep:
    """A validated sweep: its runs, expanded and without duplicates, in file order."""

    name: str
    source: str
    runs: tuple[RunSpec, ...]
    duplicates: int
    """Runs listed more than once (by several grids) and kept once."""
    baseline: str | None
    """``[report] baseline``: the planner the report compares the others with."""
    metric: str
    """``[report] metric``: ``objective`` (each run's own), an objective's name, or a
    whole-world metric (:data:`~activeslam.runs.WORLD_METRICS`)."""
    document: Mapping[str, Any]
    """The TOML tables as read."""
    labels: Mapping[str, str] = field(default_factory=dict)
    """A planner's ``label`` from the file, by its :func:`~activeslam.runs.planner_label`."""
    grid_planners: tuple[tuple[str, ...], ...] = ()
    """The planner labels of each grid, in file order."""
    keep_paths: bool = False
    """``keep_paths``: store each run's true and estimated poses with its outcome."""
    timeout: float | None = None
    """``timeout``: seconds one run may take (``None``: no limit); a run over it is
    stored as failed (``RunTimeout``)."""


def recorded_labels(documents: Iterable[Any]) -> dict[str, str]:
    """The ``label`` each of the sweep ``documents`` (as a store records them) gives a
    planner, by its :func:`~activeslam.runs.planner_label` (a later sweep's first). Entries
    not of a sweep file's form are passed over: a document was checked when its sweep ran."""
    labels: dict[str, str] = {}
    for document in documents:
        if not isinstance(document, Mapping):
            continue
        grids = document.get("grid")
        tables = (
            [document, *(g for g in grids if isinstance(g, Mapping))]
            if isinstance(grids, list)
            else [document]
        )
        for table in tables:
            planners = table.get("planners")
            for planner in planners if isinstance(planners, list) else []:
                if not isinstance(planner, Mapping):
                    continue
                name, options, label = planner.get("name"), planner.get("options", {}), planner.get("label")
                if isinstance(name, str) and isinstance(options, Mapping) and isinstance(label, str):
                    spec = RunSpec(
                        "", name, tuple((str(k), v) for k, v in options.items() if k != "objective")
                    )
                    labels[planner_label(name, spec.options)] = label
    return labels


def builtin_sweeps() -> list[str]:
    """Names of the sweeps shipped with activeslam."""
    return builtin_names("sweeps")


def builtin_sweep_tables(name: str) -> dict[str, Any]:
    """The tables of built-in sweep ``name`` as read (to change before :func:`sweep_from_tables`)."""
    return read_builtin("sweeps", name, "sweep", SweepError)


def load_sweep(name_or_path: str | Path, *, registry: Registry | None = None) -> Sweep:
    """A sweep file by path, or a built-in sweep by name."""
    document = read_toml(name_or_path, folder="sweeps", kind="sweep", error=SweepError)
    return sweep_from_tables(
        document.tables, source=document.source, name=document.name, folder=document.folder, registry=registry
    )


def sweep_from_tables(
    document: Mapping[str, Any],
    *,
    source: str = "<tables>",
    name: str = "sweep",
    folder: Path | None = None,
    registry: Registry | None = None,
) -> Sweep:
    """A sweep from parsed tables; scenario paths are relative to ``folder`` (else the
    working directory), and names that are no file are built-in scenarios."""
    return _Reader(document, source, folder, registry or default_registry()).sweep(name)


class _Reader:
    """Validates a sweep document; every error names the source and the field."""

    def __init__(self, document: Mapping[str, Any], source: str, folder: Path | None, registry: Registry):
        self.document = document
        self.source = source
        self.folder = folder
        self.registry = registry
        self.scenarios: dict[str, Scenario] = {}
        self.labels: dict[str, str] = {}
        self.grid_labels: list[str] = []

    def fail(self, where: str, message: str) -> SweepError:
        return SweepError(f"{self.source}: {where}: {message}" if where else f"{self.source}: {message}")

    def sweep(self, default_name: str) -> Sweep:
        document = self.document
        self.check_keys(document, TOP_KEYS, "")
        name = document.get("name", default_name)
        if not isinstance(name, str) or not name.strip():
            raise self.fail("name", f"must be a non-empty string, got {name!r}")
        grids = document.get("grid")
        if grids is None:
            tables: list[tuple[str, Mapping[str, Any]]] = [("", {})]
        elif isinstance(grids, list) and grids and all(isinstance(g, Mapping) for g in grids):
            tables = [(f"grid[{i}].", grid) for i, grid in enumerate(grids)]
        else:
            raise self.fail("grid", f"must be one or more [[grid]] tables, got {grids!r}")
        keep_paths = document.get("keep_paths", False)
        if not isinstance(keep_paths, bool):
            raise self.fail("keep_paths", f"must be true or false, got {keep_paths!r}")
        timeout = document.get("timeout")
        if timeout is not None:
            try:
                timeout = RUN_TIMEOUT.check(timeout)
            except ConfigurationError as exc:
                raise self.fail("", f"{exc} (seconds one run may take)") from None
        runs: dict[str, RunSpec] = {}
        listed = 0
        planners: set[str] = set()
        grid_planners = []
        for prefix, grid in tables:
            self.check_keys(grid, GRID_KEYS, prefix.rstrip("."))
            self.grid_labels = []
            for spec in self.expand(prefix, grid):
                listed += 1
                planners.update({spec.planner, planner_label(spec.planner, spec.options)})
                runs.setdefault(spec.key, spec)
            grid_planners.append(tuple(self.grid_labels))
        baseline, metric = self.report(planners | set(self.labels.values()))
        return Sweep(
            name=name,
            source=self.source,
            runs=tuple(runs.values()),
            duplicates=listed - len(runs),
            baseline=baseline,
            metric=metric,
            document=MappingProxyType(dict(document)),
            labels=MappingProxyType(dict(self.labels)),
            grid_planners=tuple(grid_planners),
            keep_paths=keep_paths,
            timeout=timeout,
        )

    def check_keys(self, table: Mapping[str, Any], allowed: set[str], where: str) -> None:
        for key in table:
            if key not in allowed:
                field = f"{where}.{key}" if where else key
                raise self.fail(field, f"unknown field; expected: {', '.join(sorted(allowed))}")

    def value(self, prefix: str, grid: Mapping[str, Any], key: str) -> tuple[str, Any]:
        """A grid's own value of ``key``, else the top level's; and the field it came from."""
        if key in grid:
            return prefix + key, grid[key]
        if key in self.document and key != "grid":
            return key, self.document[key]
        return "", None

    def expand(self, prefix: str, grid: Mapping[str, Any]) -> Iterator[RunSpec]:
        where, scenarios_value = self.value(prefix, grid, "scenarios")
        if where == "":
            raise self.fail("", f"missing field {prefix}scenarios")
        scenarios = [
            self.scenario(f"{where}[{i}]", s) for i, s in enumerate(self.strings(where, scenarios_value))
        ]
        where_update, update_value = self.value(prefix, grid, "filter_update")
        if where_update:
            scenarios = [
                self.with_filter_update(f"{where_update}[{i}]", scenario, update)
                for scenario in scenarios
                for i, update in enumerate(self.strings(where_update, update_value))
            ]
        where, planners_value = self.value(prefix, grid, "planners")
        if where == "":
            raise self.fail("", f"missing field {prefix}planners")
        if not isinstance(planners_value, list) or not planners_value:
            raise self.fail(where, f"must be a non-empty list of planners, got {planners_value!r}")
        where_objectives, objectives_value = self.value(prefix, grid, "objectives")
        objectives = (
            [DEFAULT_OBJECTIVE]
            if where_objectives == ""
            else [
                self.objective(f"{where_objectives}[{i}]", o)
                for i, o in enumerate(self.strings(where_objectives, objectives_value))
            ]
        )
        built = [self.planner(f"{where}[{i}]", p, objectives) for i, p in enumerate(planners_value)]
        planners = [(name, options) for name, options, _ in built]
        where_steps, steps_value = self.value(prefix, grid, "steps")
        where_seeds, seeds_value = self.value(prefix, grid, "seeds")
        if where_seeds == "":
            raise self.fail(
                prefix + "seeds" if prefix else "seeds",
                "missing; give a count (seeds 0 … count − 1), a list of seeds, or {start, count}",
            )
        seeds = self.seeds(where_seeds, seeds_value)
        regret_horizon = self.regret_horizon(*self.value(prefix, grid, "regret_horizon"))
        for scenario in scenarios:
            self.check_planners(where, built, scenario)
            lengths = [scenario.steps] if where_steps == "" else self.steps(where_steps, steps_value)
            tables = canonical_json(dict(scenario.document))
            for length in lengths:
                self.check_runs(where, built, scenario, length)
                for objective in objectives:
                    for planner, options in planners:
                        for seed in seeds:
                            yield RunSpec(
                                scenario.name,
                                planner,
                                options,
                                length,
                                seed,
                                objective,
                                tables,
                                regret_horizon,
                            )

    def check_planners(
        self, where: str, planners: Sequence[tuple[str, Any, Planner]], scenario: Scenario
    ) -> None:
        """Planners that check their options against a problem
        (:class:`~activeslam.planning.ProblemCheckingPlanner`, e.g. ``circular``'s ``index``)
        do so against each scenario's models and ``U``."""
        for i, (_, _, planner) in enumerate(planners):
            if not isinstance(planner, ProblemCheckingPlanner):
                continue
            try:
                planner.check_problem(scenario.problem)
            except ConfigurationError as exc:
                raise self.fail(f"{where}[{i}]", f"with scenario {scenario.name!r}: {exc}") from None

    def check_runs(
        self, where: str, planners: Sequence[tuple[str, Any, Planner]], scenario: Scenario, steps: int
    ) -> None:
        """Planners that can tell that a run of ``steps`` steps on a scenario cannot but
        fail (:class:`~activeslam.planning.RunCheckingPlanner`: a first search over
        ``max_nodes``, a grid too fine) are refused for that scenario and length."""
        for i, (_, _, planner) in enumerate(planners):
            if not isinstance(planner, RunCheckingPlanner):
                continue
            try:
                planner.check_run(scenario.problem, steps)
            except ConfigurationError as exc:
                raise self.fail(
                    f"{where}[{i}]",
                    f"with scenario {scenario.name!r} and {steps} steps, every run fails: {exc}",
                ) from None

    def strings(self, where: str, value: Any) -> list[str]:
        values = [value] if isinstance(value, str) else value
        if not isinstance(values, list) or not values or not all(isinstance(v, str) for v in values):
            raise self.fail(where, f"must be a name or a non-empty list of names, got {value!r}")
        return values

    def scenario(self, where: str, value: str) -> Scenario:
        if value not in self.scenarios:
            candidate = self.folder / value if self.folder is not None else None
            target: str | Path = candidate if candidate is not None and candidate.is_file() else value
            try:
                self.scenarios[value] = load_scenario(target, registry=self.registry)
            except ScenarioError as exc:
                raise self.fail(where, str(exc)) from None
        return self.scenarios[value]

    def with_filter_update(self, where: str, scenario: Scenario, update: str) -> Scenario:
        """``scenario`` with its filter's ``[filter] update`` set (``filter_update = …``)."""
        try:
            return with_filter_update(scenario, update, field="filter_update", registry=self.registry)
        except ConfigurationError as exc:
            raise self.fail(where, str(exc)) from None

    def objective(self, where: str, value: str) -> str:
        known = self.registry.components("objective")
        if value not in known:
            raise self.fail(where, f"unknown objective {value!r}; known: {', '.join(sorted(known))}")
        return value

    def planner(
        self, where: str, value: Any, objectives: Sequence[str]
    ) -> tuple[str, tuple[tuple[str, Any], ...], Planner]:
        if isinstance(value, str):
            value = {"name": value}
        if not isinstance(value, Mapping):
            raise self.fail(where, f"must be a planner name or a table {{name, options}}, got {value!r}")
        self.check_keys(value, PLANNER_KEYS, where)
        name, options, label = value.get("name"), value.get("options", {}), value.get("label")
        if not isinstance(name, str):
            raise self.fail(f"{where}.name", f"must be a planner name, got {name!r}")
        if label is not None and (not isinstance(label, str) or not label.strip()):
            raise self.fail(f"{where}.label", f"must be a non-empty string, got {label!r}")
        if not isinstance(options, Mapping):
            raise self.fail(f"{where}.options", f"must be a table of options, got {options!r}")
        if "objective" in options:
            raise self.fail(f"{where}.options.objective", "set the objectives field instead")
        try:
            spec = RunSpec("", name, tuple(options.items()), objective=objectives[0])
            planner = self.registry.create("planner", name, **spec.planner_options(self.registry))
        except ConfigurationError as exc:
            raise self.fail(where, str(exc)) from None
        own = planner_label(name, spec.options)
        if label is not None and self.labels.setdefault(own, label) != label:
            raise self.fail(f"{where}.label", f"{own} is labelled {self.labels[own]!r} already")
        self.grid_labels.append(own)
        return name, spec.options, planner

    def steps(self, where: str, value: Any) -> list[int]:
        values = value if isinstance(value, list) else [value]
        try:
            if not values:
                raise ConfigurationError(f"{where} must not be empty")
            return [
                RUN_STEPS.check(v, f"{where}[{i}]" if isinstance(value, list) else where)
                for i, v in enumerate(values)
            ]
        except ConfigurationError as exc:
            raise SweepError(f"{self.source}: {exc}") from None

    def regret_horizon(self, where: str, value: Any) -> int:
        """``regret_horizon``: record greedy's regret at that horizon (0 when not given)."""
        if where == "":
            return 0
        try:
            return int(RUN_STEPS.check(value, where))
        except ConfigurationError as exc:
            raise SweepError(f"{self.source}: {exc}") from None

    def seeds(self, where: str, value: Any) -> list[int]:
        try:
            if isinstance(value, Mapping):
                self.check_keys(value, {"start", "count"}, where)
                start = SEED.check(value.get("start", 0), f"{where}.start")
                count = SEED_COUNT.check(value.get("count"), f"{where}.count")
                if start + count - 1 > MAX_SEED:
                    raise ConfigurationError(
                        f"{where}: the last seed, start + count - 1 = {start + count - 1}, "
                        f"must be at most {MAX_SEED:_}"
                    )
                return list(range(start, start + count))
            if isinstance(value, list):
                seeds = [SEED.check(v, f"{where}[{i}]") for i, v in enumerate(value)]
                if not seeds or len(set(seeds)) != len(seeds):
                    raise ConfigurationError(f"{where} must be a non-empty list of distinct seeds")
                return seeds
            return list(range(SEED_COUNT.check(value, where)))
        except SweepError:
            raise
        except ConfigurationError as exc:
            raise SweepError(f"{self.source}: {exc}") from None

    def report(self, planners: set[str]) -> tuple[str | None, str]:
        table = self.document.get("report", {})
        if not isinstance(table, Mapping):
            raise self.fail("report", f"must be a table, got {table!r}")
        self.check_keys(table, REPORT_KEYS, "report")
        baseline = table.get("baseline")
        if baseline is not None and not isinstance(baseline, str):
            raise self.fail("report.baseline", f"must be a planner's label, got {baseline!r}")
        if baseline is not None and baseline not in planners:
            raise self.fail(
                "report.baseline",
                f"{baseline!r} is none of the sweep's planners: {', '.join(sorted(planners))}",
            )
        metric = table.get("metric", OWN_METRIC)
        if not isinstance(metric, str):
            raise self.fail("report.metric", f"must be {OWN_METRIC!r} or an objective name, got {metric!r}")
        if metric != OWN_METRIC and metric not in WORLD_METRICS:
            self.objective("report.metric", metric)
        return baseline, metric
