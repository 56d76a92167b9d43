"""Statistics of stored runs: per scenario × steps × objective × planner, mean with a 95 %
Student-t interval, paired differences against a baseline planner on common seeds, and
the median time of one decision."""

from __future__ import annotations

import hashlib
import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import stats

from .errors import ActiveSlamError, ConfigurationError
from .planning import DiagonalObjective
from .registry import Registry, default_registry
from .runs import (
    OWN_METRIC,
    STORED_SINCE,
    WORLD_METRICS,
    Outcome,
    RunFailure,
    RunSpec,
    RunSummary,
    planner_label,
    planner_takes_objective,
)


def mean_ci(values: Sequence[float], confidence: float = 0.95) -> tuple[float, float, float]:
    """Mean and two-sided Student-t confidence interval; the interval is NaN for one value."""
    data = np.asarray(values, dtype=float)
    mean = float(data.mean())
    if data.size < 2:
        return mean, float("nan"), float("nan")
    half = float(stats.t.ppf(0.5 + confidence / 2, data.size - 1) * data.std(ddof=1) / np.sqrt(data.size))
    return mean, mean - half, mean + half


def paired(name: str, better: Sequence[float], baseline: Sequence[float]) -> dict[str, Any]:
    """Paired comparison on common seeds: how often and by how much ``better`` wins. The
    relative difference is the mean over seeds of each seed's difference over its
    ``|baseline|``, so each seed's term has that seed's sign; seeds whose baseline is near 0
    can outweigh the rest, and the mean's sign then differ from the mean difference's."""
    a, b = np.asarray(better), np.asarray(baseline)
    mean, low, high = mean_ci(a - b)
    return {
        "comparison": name,
        "win_rate": float(np.mean(a < b)),
        "mean_difference": mean,
        "ci95": [low, high],
        "mean_relative_difference": float(np.mean((a - b) / np.abs(b))),
    }


GroupKey = tuple[str, int, str]
"""``(scenario, steps, objective)``: the runs a report compares planners on (the scenario
by its :func:`scenario_labels` label)."""


def tables_digest(tables: str) -> str:
    """SHA-256 (hex) of a scenario's tables as canonical JSON: what the scenario *is*."""
    return hashlib.sha256(tables.encode()).hexdigest()


def scenario_labels(specs: Iterable[RunSpec]) -> dict[tuple[str, str], str]:
    """How a report names each scenario, by name and :func:`tables_digest`: its name when
    no other content of the stored runs has that name, else ``name#`` and the shortest
    prefix of the digest, six digits at least, that tells that name's contents apart."""
    contents: dict[str, set[str]] = {}
    for spec in specs:
        contents.setdefault(spec.scenario, set()).add(tables_digest(spec.tables))
    labels = {}
    for name, digests in contents.items():
        if len(digests) == 1:
            labels[name, next(iter(digests))] = name
            continue
        width = next(n for n in range(6, 65) if len({d[:n] for d in digests}) == len(digests))
        labels.update({(name, d): f"{name}#{d[:width]}" for d in digests})
    return labels


DISTANCE_POINTS = 201
"""Distances at which :meth:`Group.against_distance` reads each run's series."""


@dataclass
class Group:
    """The stored runs of one planner (with its options) on one scenario, run length and
    objective."""

    scenario: str
    """The scenario's label (:func:`scenario_labels`): its name, unless other contents
    share it."""
    digest: str
    """:func:`tables_digest` of the scenario's tables."""
    steps: int
    objective: str
    planner: str
    """How the report names the planner: its sweep file's ``label``, else
    :attr:`configured`."""
    name: str
    """The planner's registered name."""
    configured: str = ""
    """The planner's :func:`~activeslam.runs.planner_label`: its name, with its options
    if it has any (``hybrid(horizon=2)``)."""
    summaries: list[RunSummary] = field(default_factory=list)
    failures: list[RunFailure] = field(default_factory=list)

    @property
    def key(self) -> GroupKey:
        """The group's scenario, run length and objective."""
        return (self.scenario, self.steps, self.objective)

    def values(self, metric: str) -> dict[int, float]:
        """The final ``metric`` of each successful run, by seed (NaN where not finite)."""
        if metric in WORLD_METRICS:
            return self.world_values(metric)
        found = {}
        for summary in self.summaries:
            name = summary.spec.objective if metric == OWN_METRIC else metric
            if name not in summary.final_objectives:
                raise ConfigurationError(
                    f"metric {metric!r} is not stored with the runs; stored: "
                    + ", ".join([OWN_METRIC, *sorted(summary.final_objectives), *WORLD_METRICS])
                )
            value = summary.final_objectives[name]
            found[summary.spec.seed] = float("nan") if value is None else value
        return found

    def world_values(self, metric: str) -> dict[int, float]:
        """The whole-world ``metric`` (a key of :data:`WORLD_METRICS`) of each successful
        run, by seed (NaN where not finite); an error for runs stored without it."""
        found = {}
        version, witness = STORED_SINCE[metric]
        for summary in self.summaries:
            if getattr(summary, witness) is None:
                raise ConfigurationError(
                    f"metric {metric!r} is not stored with the runs of {self.planner} on {self.scenario} "
                    f"(stored before schema version {version})"
                )
            value = getattr(summary, WORLD_METRICS[metric])
            found[summary.spec.seed] = float("nan") if value is None else float(value)
        return found

    def mean_mapped_fraction(self) -> float | None:
        """Mean over the runs of the fraction of the world's landmarks mapped at the end
        (``None`` if no run has it stored, or the world has no landmark)."""
        fractions = [s.mapped / s.landmarks for s in self.summaries if s.mapped is not None and s.landmarks]
        return float(np.mean(fractions)) if fractions else None

    def median_decision_seconds(self) -> float | None:
        """Median time of one decision over every decision of every run."""
        times = [t for s in self.summaries for t in s.decision_seconds]
        return float(np.median(times)) if times else None

    def mean_nodes_per_decision(self) -> float | None:
        """Mean predicted filter steps of one decision, over every decision of every run
        that has them stored (``None`` if none has: runs stored before schema version 4)."""
        nodes = [n for s in self.summaries for n in s.nodes]
        return float(np.mean(nodes)) if nodes else None

    def regret_row(self) -> dict[str, Any] | None:
        """Greedy's regret over every decision of the runs that recorded it (``None`` if
        none did): its distribution, how often greedy's first control differs from the
        optimum's, and that fraction in each third of a run."""
        decisions = [
            (k / len(s.regret), r) for s in self.summaries if s.regret for k, r in enumerate(s.regret)
        ]
        if not decisions:
            return None
        regret = np.array([r["regret"] for _, r in decisions], dtype=float)
        relative = regret / np.abs([r["optimal_objective"] for _, r in decisions])
        differs = np.array([r["differs"] for _, r in decisions], dtype=bool)
        where = np.array([w for w, _ in decisions])
        mean, low, high = mean_ci(regret.tolist())
        thirds = [differs[(where >= a / 3) & (where < (a + 1) / 3)] for a in range(3)]
        return {
            "runs": sum(1 for s in self.summaries if s.regret),
            "decisions": len(decisions),
            "horizon": max(int(r["horizon"]) for _, r in decisions),
            "mean_regret": _number(mean),
            "ci95": [_number(low), _number(high)],
            "median_regret": float(np.median(regret)),
            "p90_regret": float(np.quantile(regret, 0.9)),
            "mean_relative_regret": _number(float(np.mean(relative))),
            "differs": float(differs.mean()),
            "differs_by_third": [float(t.mean()) if t.size else None for t in thirds],
        }

    def histories(self) -> np.ndarray:
        """``(runs, n + 1)`` trace(P)/M over steps ``0 … n``, by seed (:func:`_up_to_shortest`)."""
        ordered = sorted(self.summaries, key=lambda s: s.spec.seed)
        return _up_to_shortest([s.trace_per_state for s in ordered])

    def coverage(self) -> np.ndarray | None:
        """``(runs, n + 1)`` mapped fraction (landmarks mapped / landmarks in the world)
        over steps ``0 … n`` (:func:`_up_to_shortest`), by seed, of the runs stored with
        their counts per step (``None`` if none is: runs stored before schema version 6, or
        a world without landmarks)."""
        ordered = sorted(self.summaries, key=lambda s: s.spec.seed)
        rows = [fraction for s in ordered if (fraction := _mapped_fraction(s)) is not None]
        return _up_to_shortest(rows) if rows else None

    def against_distance(
        self, values: Callable[[RunSummary], Sequence[float | None] | None], points: int = DISTANCE_POINTS
    ) -> tuple[np.ndarray, np.ndarray] | None:
        """``(distances, rows)``: ``points`` distances travelled from 0 to the shortest run's
        whole path [m], and ``(runs, points)`` each run's ``values`` (one per step, ``None``
        where not finite, or ``None`` for a run without them) at the first step by which it
        had travelled that far, by seed. ``None`` if no run has both its ``travelled`` series
        and ``values`` (runs stored before the series were kept), or none of them moved."""
        ordered = sorted(self.summaries, key=lambda s: s.spec.seed)
        kept = [
            (np.asarray(s.series["travelled"], dtype=float), np.asarray(found, dtype=float))
            for s in ordered
            if "travelled" in s.series and (found := values(s)) is not None
        ]
        if not kept or (reach := min(travelled[-1] for travelled, _ in kept)) <= 0:
            return None
        distances = np.linspace(0.0, reach, points)
        rows = [series[np.searchsorted(travelled, distances)] for travelled, series in kept]
        return distances, np.array(rows)


def _up_to_shortest(rows: Sequence[Sequence[float]]) -> np.ndarray:
    """``(runs, n + 1)`` the per-step ``rows`` up to the last step ``n`` of the shortest:
    a travel budget (``[run] max_distance``) ends each run at its own step, and a band over
    the runs is drawn where every run has a value."""
    length = min(len(row) for row in rows)
    return np.array([np.asarray(row, dtype=float)[:length] for row in rows])


ALMOST_ALL_MAPPED = 99.9
"""The highest percentage shown for a mean mapped fraction below one."""


def mapped_percent(fraction: float | None) -> str:
    """The mean mapped fraction as a percentage to one decimal, ``100 %`` only when every
    run mapped every landmark (99.96 % is shown as 99.9 %, not rounded up to all of them)."""
    if fraction is None:
        return "—"
    if fraction >= 1.0:
        return "100 %"
    return f"{min(100 * fraction, ALMOST_ALL_MAPPED):.1f} %"


def _mapped_fraction(summary: RunSummary) -> list[float] | None:
    """The mapped fraction at each step, if the run kept its counts and the world has landmarks."""
    if not summary.mapped_per_step or not summary.landmarks:
        return None
    return [count / summary.landmarks for count in summary.mapped_per_step]


def _kept(name: str) -> Callable[[RunSummary], list[float | None] | None]:
    """The run's kept series ``name``, if it kept it."""
    return lambda summary: summary.series.get(name)


def group_outcomes(outcomes: Iterable[Outcome], labels: Mapping[str, str] | None = None) -> list[Group]:
    """Outcomes grouped by scenario (its content, not its name: see :func:`scenario_labels`),
    steps, objective and planner (its :func:`~activeslam.runs.planner_label`), sorted in
    that order; each planner named by its label in ``labels`` (a sweep file's ``label``,
    by planner label) where it has one."""
    listed = list(outcomes)
    scenarios = scenario_labels(o.spec for o in listed)
    named = labels or {}
    groups: dict[tuple[str, int, str, str], Group] = {}
    for outcome in listed:
        spec = outcome.spec
        configured = planner_label(spec.planner, spec.options)
        digest = tables_digest(spec.tables)
        scenario = scenarios[spec.scenario, digest]
        key = (scenario, spec.steps, spec.objective, configured)
        group = groups.setdefault(
            key,
            Group(
                scenario,
                digest,
                spec.steps,
                spec.objective,
                named.get(configured, configured),
                spec.planner,
                configured,
            ),
        )
        if isinstance(outcome, RunSummary):
            group.summaries.append(outcome)
        else:
            group.failures.append(outcome)
    return [groups[key] for key in sorted(groups)]


def _number(value: float | None) -> float | None:
    return None if value is None or not math.isfinite(value) else value


@dataclass(frozen=True)
class Report:
    """The statistics of a set of outcomes for one metric and baseline."""

    groups: list[Group]
    metric: str
    baseline: str | None
    why_metric: str = ""
    """Why the report ranks by :attr:`metric` when it was not asked for (:func:`default_metric`)."""

    @classmethod
    def of(
        cls,
        outcomes: Iterable[Outcome],
        *,
        metric: str | None = OWN_METRIC,
        baseline: str | None = None,
        labels: Mapping[str, str] | None = None,
    ) -> Report:
        """The report of ``outcomes`` by ``metric`` (``None``: :func:`default_metric`);
        ``baseline`` is a planner's label (its sweep file's, from ``labels``), its
        :func:`~activeslam.runs.planner_label` or its name."""
        listed = list(outcomes)
        groups = group_outcomes(listed, labels)
        if baseline is not None and not any(baseline in (g.planner, g.configured, g.name) for g in groups):
            known = sorted({n for g in groups for n in (g.planner, g.configured, g.name)})
            raise ConfigurationError(
                f"baseline {baseline!r} is none of the stored planners: {', '.join(known)}"
            )
        why = ""
        if metric is None:
            metric, why = default_metric(listed)
        report = cls(groups, metric, baseline, why)
        for group in groups:
            group.values(metric)  # an unknown metric fails here, before anything is printed
        return report

    def rows(self) -> list[dict[str, Any]]:
        """One row per group: runs, failures, mean and 95 % interval, median decision time."""
        rows = []
        for group in self.groups:
            values = list(group.values(self.metric).values())
            mean, low, high = mean_ci(values) if values else (math.nan, math.nan, math.nan)
            if cannot_be_negative(self.metric_of(group)):
                low = max(low, 0.0)  # NaN (one run) stays NaN
            rows.append(
                {
                    "scenario": group.scenario,
                    "scenario_sha256": group.digest,
                    "steps": group.steps,
                    "objective": group.objective,
                    "planner": group.planner,
                    "configured": group.configured,
                    "runs": len(group.summaries),
                    "failed": len(group.failures),
                    "mean": _number(mean),
                    "ci95": [_number(low), _number(high)],
                    "median_decision_seconds": group.median_decision_seconds(),
                    "mean_nodes_per_decision": group.mean_nodes_per_decision(),
                    "mean_mapped_fraction": group.mean_mapped_fraction(),
                }
            )
        return rows

    def metric_of(self, group: Group) -> str:
        """The metric ``group`` is scored by: its runs' objective for :data:`OWN_METRIC`."""
        return group.objective if self.metric == OWN_METRIC else self.metric

    def regret_rows(self) -> list[dict[str, Any]]:
        """One row per group whose runs recorded greedy's regret (:meth:`Group.regret_row`)."""
        rows = []
        for group in self.groups:
            row = group.regret_row()
            if row is not None:
                rows.append(
                    {"scenario": group.scenario, "steps": group.steps, "planner": group.planner, **row}
                )
        return rows

    def baseline_of(self, key: GroupKey) -> Group | None:
        """The baseline's group among the groups of ``key``: by label, else by a unique name."""
        if self.baseline is None:
            return None
        candidates = [g for g in self.groups if g.key == key]
        exact = [g for g in candidates if self.baseline in (g.planner, g.configured)]
        named = [g for g in candidates if g.name == self.baseline]
        if exact:
            return exact[0]
        return named[0] if len(named) == 1 else None

    def comparisons(self) -> list[dict[str, Any]]:
        """Each planner against the baseline on the seeds both have, per scenario, steps and
        objective (a wins a seed when its metric is lower)."""
        rows = []
        for group in self.groups:
            base = self.baseline_of(group.key)
            if base is None or base is group:
                continue
            mine, theirs = group.values(self.metric), base.values(self.metric)
            seeds = sorted(set(mine) & set(theirs))
            if not seeds:
                continue
            with np.errstate(divide="ignore", invalid="ignore"):
                result = paired(
                    f"{group.planner} vs {base.planner}", [mine[s] for s in seeds], [theirs[s] for s in seeds]
                )
            rows.append(
                {
                    "scenario": group.scenario,
                    "steps": group.steps,
                    "objective": group.objective,
                    "planner": group.planner,
                    "baseline": base.planner,
                    "seeds": len(seeds),
                    **result,
                    "mean_difference": _number(result["mean_difference"]),
                    "ci95": [_number(v) for v in result["ci95"]],
                    "mean_relative_difference": _number(result["mean_relative_difference"]),
                }
            )
        return rows

    def failures(self) -> list[dict[str, Any]]:
        """Every failed run: its planner, scenario, steps, objective, seed and error."""
        return [
            {
                "key": f.spec.key,
                "scenario": g.scenario,
                "steps": f.spec.steps,
                "objective": f.spec.objective,
                "planner": g.planner,
                "seed": f.spec.seed,
                "error": f.error,
            }
            for g in self.groups
            for f in g.failures
        ]

    def to_dict(self) -> dict[str, Any]:
        """The JSON object of ``activeslam report --json``."""
        return {
            "metric": self.metric,
            "why_metric": self.why_metric,
            "intervals": INTERVALS,
            "baseline": self.baseline,
            "runs": sum(len(g.summaries) + len(g.failures) for g in self.groups),
            "failed": sum(len(g.failures) for g in self.groups),
            "rows": self.rows(),
            "paired": self.comparisons(),
            "failures": self.failures(),
            "regret": self.regret_rows(),
        }


INTERVALS = (
    "95 % Student-t intervals of the mean over seeds; of a metric that cannot be negative "
    "(the whole-world metrics, the trace family) the lower end is cut at 0"
)
"""How the report's intervals are made, as its header and ``--json`` say."""

OF_THE_WHOLE_RUN = frozenset({"steps_to_90", "distance_to_90"})
"""The report metrics that are of the whole run, not of its last step."""


def when(metric: str) -> str:
    """How a report says when ``metric`` is taken: `` at the last step``, or nothing for
    one of :data:`OF_THE_WHOLE_RUN`."""
    return "" if metric in OF_THE_WHOLE_RUN else " at the last step"


def _fmt(value: float | None, spec: str = ".5g") -> str:
    return "—" if value is None else format(value, spec)


def _with_interval(mean: float | None, interval: Sequence[float | None], spec: str = ".5g") -> str:
    """``mean [low, high]``, each formatted with ``spec``."""
    return f"{_fmt(mean, spec)} [{_fmt(interval[0], spec)}, {_fmt(interval[1], spec)}]"


def format_report(report: Report, *, title: str = "") -> str:
    """The report as text tables for people."""
    data = report.to_dict()
    metric = "each run's own objective" if report.metric == OWN_METRIC else report.metric
    why = f" ({report.why_metric})" if report.why_metric else ""
    lines = [
        f"{title}{': ' if title else ''}{data['runs']} runs, {data['failed']} failed; "
        f"metric: {metric}{when(report.metric)}{why}",
        f"{INTERVALS}.",
        "",
    ]
    minimises = {g.planner: _minimises(g.name) for g in report.groups}
    header = [
        "scenario",
        "steps",
        "objective",
        "planner",
        "runs",
        "failed",
        "mean [95 % CI]",
        "decision",
        "nodes/decision",
        "mapped",
    ]
    table = [
        [
            r["scenario"],
            str(r["steps"]),
            r["objective"] if minimises[r["planner"]] else "—",
            r["planner"],
            str(r["runs"]),
            str(r["failed"]),
            _with_interval(r["mean"], r["ci95"]),
            "—" if r["median_decision_seconds"] is None else f"{1e3 * r['median_decision_seconds']:.3g} ms",
            _fmt(r["mean_nodes_per_decision"], ".4g"),
            mapped_percent(r["mean_mapped_fraction"]),
        ]
        for r in data["rows"]
    ]
    lines += _columns(header, table)
    if report.baseline is None:
        lines += [
            "",
            "No baseline: give --baseline PLANNER (or [report] baseline in the sweep) "
            "for paired differences.",
        ]
    elif data["paired"]:
        lines += [
            "",
            f"Paired against {report.baseline} on common seeds (a wins a seed when its metric is lower):",
        ]
        header = [
            "scenario",
            "steps",
            "objective",
            "planner",
            "seeds",
            "wins",
            "mean difference [95 % CI]",
            "relative",
        ]
        table = [
            [
                p["scenario"],
                str(p["steps"]),
                p["objective"] if minimises[p["planner"]] else "—",
                p["planner"],
                str(p["seeds"]),
                f"{100 * p['win_rate']:.1f} %",
                _with_interval(p["mean_difference"], p["ci95"], "+.3e"),
                "—"
                if p["mean_relative_difference"] is None
                else f"{100 * p['mean_relative_difference']:+.1f} %",
            ]
            for p in data["paired"]
        ]
        lines += _columns(header, table)
    if data["regret"]:
        lines += [
            "",
            "Greedy's regret at each decision (its N-step objective minus the exhaustive optimum's):",
        ]
        header = ["scenario", "steps", "planner", "N", "decisions", "mean [95 % CI]"]
        header += ["relative", "differs", "by third"]
        table = [
            [
                r["scenario"],
                str(r["steps"]),
                r["planner"],
                str(r["horizon"]),
                str(r["decisions"]),
                _with_interval(r["mean_regret"], r["ci95"], ".3e"),
                "—" if r["mean_relative_regret"] is None else f"{100 * r['mean_relative_regret']:.2f} %",
                f"{100 * r['differs']:.1f} %",
                " / ".join("—" if t is None else f"{100 * t:.0f} %" for t in r["differs_by_third"]),
            ]
            for r in data["regret"]
        ]
        lines += _columns(header, table)
    if data["failures"]:
        lines += ["", "Failed runs:"]
        for failure in data["failures"][:20]:
            lines.append(
                f"  {failure['planner']} on {failure['scenario']}, {failure['steps']} steps, "
                f"seed {failure['seed']}: {failure['error']}"
            )
        if len(data["failures"]) > 20:
            lines.append(f"  … and {len(data['failures']) - 20} more (see --json)")
    return "\n".join(lines)


def _minimises(planner: str) -> bool:
    """Whether planner ``planner`` minimises the objective it is given (a planner no
    longer registered is taken to)."""
    try:
        return planner_takes_objective(planner)
    except ActiveSlamError:
        return True


def _columns(header: list[str], rows: list[list[str]]) -> list[str]:
    widths = [max(len(cell) for cell in column) for column in zip(header, *rows, strict=True)]
    return [
        "  ".join(cell.ljust(width) for cell, width in zip(row, widths, strict=True)).rstrip()
        for row in [header, ["-" * w for w in widths], *rows]
    ]


def report_figures(report: Report) -> dict[str, Any]:
    """The report's figures, one panel per scenario, steps and objective in that order, the
    planners in one order in every panel (the baseline first, the others by label).

    Parameters
    ----------
    report
        The report; groups without a successful run are left out.

    Returns
    -------
    dict
        ``distribution.png``: the final metric per planner, a box and every run;
        ``trace.png``: trace(P)/M over time per planner, mean and 95 % interval;
        ``coverage.png``: the mapped fraction over time per planner, likewise, only when
        some runs are stored with their landmarks mapped per step (:meth:`Group.coverage`;
        a group without them is left out of it); ``distance.png``: the mapped fraction,
        the world uncertainty and the world error against the distance travelled per
        planner, likewise, one row of panels per scenario, steps and objective, only when
        some runs are stored with those series (:meth:`Group.against_distance`). Each a
        matplotlib ``Figure``.
    """
    from .plot import (
        MAPPED_FRACTION,
        coverage_band_figure,
        distance_band_figure,
        distribution_figure,
        metric_label,
        trace_band_figure,
    )

    ran = [g for g in report.groups if g.summaries]
    baselines = {g.planner for g in ran if report.baseline in (g.planner, g.name)}
    panels: dict[GroupKey, dict[str, Group]] = {}
    for group in sorted(ran, key=lambda g: (g.key, g.planner not in baselines, g.planner)):
        panels.setdefault(group.key, {})[group.planner] = group

    def title(key: GroupKey) -> str:
        """The panel's scenario, run length and objective; where a travel budget ended runs
        early, the steps they ended at."""
        scenario, steps, objective = key
        ended = {len(s.trace_per_state) - 1 for g in panels[key].values() for s in g.summaries}
        length = f"{steps} steps"
        if ended != {steps}:
            length = f"at most {steps} steps (ended at {min(ended)}–{max(ended)})"
        return f"{scenario}, {length}, objective {metric_label(objective)}"

    figures = {
        "distribution.png": distribution_figure(
            {
                title(key): {label: list(g.values(report.metric).values()) for label, g in groups.items()}
                for key, groups in panels.items()
            },
            f"{metric_label(report.metric)}{when(report.metric)}",
        ),
        "trace.png": trace_band_figure(
            {
                title(key): {label: g.histories() for label, g in groups.items()}
                for key, groups in panels.items()
            }
        ),
    }
    coverage: dict[str, dict[str, np.ndarray]] = {}
    for key, groups in panels.items():
        curves = {label: g.coverage() for label, g in groups.items()}
        kept = {label: c for label, c in curves.items() if c is not None}
        if kept:
            coverage[title(key)] = kept
    if coverage:
        figures["coverage.png"] = coverage_band_figure(coverage)
    quantities = {
        MAPPED_FRACTION: _mapped_fraction,
        "world uncertainty [m²]": _kept("world_uncertainty_per_step"),
        "world error [m²]": _kept("world_error_per_step"),
    }
    by_distance: dict[str, dict[str, dict[str, tuple[np.ndarray, np.ndarray]]]] = {}
    for key, groups in panels.items():
        row: dict[str, dict[str, tuple[np.ndarray, np.ndarray]]] = {}
        for quantity, values in quantities.items():
            bands = {label: g.against_distance(values) for label, g in groups.items()}
            if found := {label: band for label, band in bands.items() if band is not None}:
                row[quantity] = found
        if row:
            by_distance[title(key)] = row
    if by_distance:
        figures["distance.png"] = distance_band_figure(by_distance)
    return figures


def _unmapped(summary: RunSummary) -> bool:
    """Whether the run ended with some of its world's landmarks not mapped."""
    return summary.mapped is not None and summary.landmarks is not None and summary.mapped < summary.landmarks


DEFAULT_WORLD_METRICS = ("world_error", "world_uncertainty")
"""What a report ranks by when some runs left landmarks unmapped, the first stored with
every run: the truth-scored metric, else the filter's own."""


def default_metric(outcomes: Iterable[Outcome]) -> tuple[str, str]:
    """The metric a report ranks by when none is asked for, and why.

    Each run's own objective (:data:`~activeslam.runs.OWN_METRIC`) where every run mapped
    every landmark of its world. Where some did not, that objective (the trace of the
    belief) is smaller the fewer landmarks the belief holds, so it ranks a planner that
    leaves the world unmapped ahead (docs/exploration.md): the report ranks instead by
    the first of :data:`DEFAULT_WORLD_METRICS` that every run has stored, which counts an
    unmapped landmark at the prior.
    """
    summaries = [o for o in outcomes if isinstance(o, RunSummary)]
    if not any(_unmapped(s) for s in summaries):
        return OWN_METRIC, ""
    for metric in DEFAULT_WORLD_METRICS:
        witness = STORED_SINCE[metric][1]
        if all(getattr(s, witness) is not None for s in summaries):
            mapped = sum(not _unmapped(s) for s in summaries)
            return metric, (
                f"the default, as {len(summaries) - mapped} of the {len(summaries)} runs left "
                "landmarks unmapped, which each run's own objective would rank ahead; "
                "--metric objective ranks by it"
            )
    return OWN_METRIC, ""


def cannot_be_negative(metric: str, registry: Registry | None = None) -> bool:
    """Whether ``metric`` (a whole-world metric or an objective's name) is never below 0:
    the whole-world metrics, and the objectives of the trace family (a
    :class:`~activeslam.planning.DiagonalObjective` with weights that are not negative,
    ``w · diag(P)`` of a covariance)."""
    if metric in WORLD_METRICS:
        return True
    try:
        objective = (registry or default_registry()).objective(metric)
    except ActiveSlamError:
        return False
    weights = objective.diagonal_weights(7) if isinstance(objective, DiagonalObjective) else None
    return weights is not None and bool(np.all(np.asarray(weights) >= 0))
