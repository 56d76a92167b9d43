"""One run of a study: what fixes it (:class:`RunSpec`), its stable key, and its outcome.

A spec carries the scenario's tables, so a worker on another machine needs no file; its
key is the SHA-256 of the canonical JSON of every parameter and the seed, so the same key
gives the same result on any worker. A run that raises becomes a :class:`RunFailure`
with its message instead of an exception, so one bad run never stops a study.
"""

from __future__ import annotations

import ctypes
import datetime as dt
import hashlib
import json
import math
import os
import socket
import threading
import time
import traceback
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field, replace
from functools import cached_property
from typing import Any

import numpy as np

from .errors import ConfigurationError
from .lookahead_value import RegretRecorder
from .metrics import METRICS
from .registry import DEFAULT_OBJECTIVE, Registry, default_registry
from .scenario import Scenario, load_scenario, scenario_from_tables
from .simulate import Run, simulate
from .specs import PlannerSpec

OWN_METRIC = "objective"
"""The report metric meaning "each run's own objective at the end"."""

WORLD_METRICS = {
    "world_uncertainty": "final_world_uncertainty",
    "map_rmse": "map_rmse",
    "robot_rmse": "robot_rmse",
    "world_error": "world_error",
    "steps_to_90": "steps_to_90",
    "distance_to_90": "distance_to_90",
}
"""The report metrics read from a run's whole-world metrics (lower is better for each),
by the :class:`RunSummary` field that holds them."""

STORED_SINCE: dict[str, tuple[int, str]] = {
    **{name: (5, "landmarks") for name in WORLD_METRICS},
    **{name: (8, "world_error") for name in ("world_error", "steps_to_90", "distance_to_90")},
}
"""For each metric of :data:`WORLD_METRICS`, the store's schema version that first kept it,
and a :class:`RunSummary` field that is ``None`` exactly for a run stored before (a
landmark count; ``world_error``, which is always finite)."""

KEY_VERSION = 1
"""Part of every key: bumped when what a key stands for changes, so old rows are not reused."""


def canonical_json(value: Any) -> str:
    """``value`` as JSON with sorted keys and no spaces: equal values, equal text.

    TOML dates and times become ISO 8601 strings; NaN and infinities are refused.
    """
    return json.dumps(value, sort_keys=True, separators=(",", ":"), allow_nan=False, default=_plain)


def _plain(value: Any) -> Any:
    if isinstance(value, dt.date | dt.time):
        return value.isoformat()
    if isinstance(value, Mapping):
        return dict(value)
    if isinstance(value, tuple):
        return list(value)
    if isinstance(value, np.generic):
        return value.item()
    raise TypeError(f"{value!r} cannot be part of a run's parameters")


def planner_label(name: str, options: Sequence[tuple[str, Any]]) -> str:
    """How reports name a planner with its options: ``hybrid(horizon=3)``, or just ``greedy``."""
    if not options:
        return name
    return f"{name}({', '.join(f'{k}={canonical_json(v)}' for k, v in options)})"


def planner_takes_objective(name: str, registry: Registry | None = None) -> bool:
    """Whether planner ``name`` minimises an objective given as its ``objective`` option
    (its capabilities say ``uses_objective``)."""
    spec = (registry or default_registry()).spec("planner", name)
    return isinstance(spec, PlannerSpec) and spec.capabilities.uses_objective


@dataclass(frozen=True)
class RunSpec:
    """Everything that fixes one run: it is all a worker needs."""

    scenario: str
    """Built-in scenario name or file path; once :meth:`resolved`, the scenario's name."""
    planner: str
    options: tuple[tuple[str, Any], ...] = ()
    """The planner's options, sorted by name (``objective`` is a field of its own)."""
    steps: int = 50
    seed: int = 0
    objective: str = DEFAULT_OBJECTIVE
    """What the planner minimises: passed as its ``objective`` option when it takes one."""
    tables: str = ""
    """The scenario's TOML tables as canonical JSON; empty until :meth:`resolved`."""
    regret_horizon: int = 0
    """Record greedy's regret at this horizon at every decision (0: do not); part of the
    key only when set, so the keys of runs without it are those of before."""

    def __post_init__(self) -> None:
        options = tuple(sorted((str(k), v) for k, v in self.options))
        if "objective" in dict(options):
            raise ConfigurationError(
                f"planner {self.planner!r}: give the objective as the run's objective, not as an option"
            )
        object.__setattr__(self, "options", options)

    def resolved(self, registry: Registry | None = None) -> RunSpec:
        """This spec with the scenario's tables filled in (loading it by name or path)."""
        if self.tables:
            return self
        scenario = load_scenario(self.scenario, registry=registry)
        return replace(self, scenario=scenario.name, tables=canonical_json(dict(scenario.document)))

    def params(self) -> dict[str, Any]:
        """The parameters the key is the hash of (a resolved spec's)."""
        if not self.tables:
            raise ConfigurationError(f"run of {self.scenario!r}: resolve the spec before taking its key")
        return {
            "key_version": KEY_VERSION,
            "scenario": self.scenario,
            "tables": json.loads(self.tables),
            "planner": self.planner,
            "options": dict(self.options),
            "objective": self.objective,
            "steps": self.steps,
            "seed": self.seed,
        } | ({"regret_horizon": self.regret_horizon} if self.regret_horizon else {})

    @cached_property
    def key(self) -> str:
        """SHA-256 (hex) of :meth:`params` as canonical JSON: stable across processes and machines."""
        return hashlib.sha256(canonical_json(self.params()).encode()).hexdigest()

    @classmethod
    def from_params(cls, params: Mapping[str, Any]) -> RunSpec:
        """The spec that :meth:`params` came from."""
        return cls(
            scenario=params["scenario"],
            planner=params["planner"],
            options=tuple(params["options"].items()),
            steps=params["steps"],
            seed=params["seed"],
            objective=params["objective"],
            tables=canonical_json(params["tables"]),
            regret_horizon=params.get("regret_horizon", 0),
        )

    def load_scenario(self, registry: Registry | None = None) -> Scenario:
        """The scenario, from the tables when resolved, else by name or path."""
        if not self.tables:
            return load_scenario(self.scenario, registry=registry)
        return scenario_from_tables(
            json.loads(self.tables), source=f"scenario {self.scenario}", name=self.scenario, registry=registry
        )

    def planner_options(self, registry: Registry | None = None) -> dict[str, Any]:
        """The options the planner is built with: ``options``, and ``objective`` if it takes one."""
        options = dict(self.options)
        if planner_takes_objective(self.planner, registry):
            options["objective"] = self.objective
        return options


def worker_name(pid: int | None = None) -> str:
    """``host:pid`` of this process (or of process ``pid`` of this host), recorded with each outcome."""
    return f"{socket.gethostname()}:{os.getpid() if pid is None else pid}"


@dataclass(frozen=True)
class RunSummary:
    """What a study keeps of a finished run."""

    spec: RunSpec
    final_trace: float
    """``trace(P_N|N)``."""
    final_trace_per_state: float
    """``trace(P_N|N) / M``, Table I's figure."""
    trace_per_state: list[float]
    """``trace(P_k|k) / M_k`` for ``k = 0 … N``."""
    decision_seconds: list[float]
    """Wall-clock time of each of the ``N`` decisions."""
    final_objectives: dict[str, float | None]
    """Every registered objective evaluated on ``P_N|N`` (``None`` where not finite)."""
    states: int
    """``M`` at the end."""
    seconds: float = 0.0
    """Wall-clock time of the whole run."""
    worker: str = field(default="", compare=False)
    true_poses: list[list[float]] = field(default_factory=list, compare=False, repr=False)
    """``(N+1, 3)`` true poses (empty when read back from a store that did not keep them)."""
    est_poses: list[list[float]] = field(default_factory=list, compare=False, repr=False)
    """``(N+1, 3)`` estimated poses, likewise."""
    nodes: list[int] = field(default_factory=list)
    """Predicted filter steps of each of the ``N`` decisions (empty when read back from a
    store older than schema version 4, which did not keep them)."""
    regret: list[dict[str, Any]] | None = None
    """Greedy's regret at each decision (:meth:`DecisionRegret.to_dict
    <activeslam.lookahead_value.DecisionRegret.to_dict>` records) for runs with a
    ``regret_horizon``, else ``None``."""
    mapped: int | None = None
    """Landmarks in the final belief (``None`` for every whole-world metric when read back
    from a store older than schema version 5, which did not keep them)."""
    landmarks: int | None = None
    """Landmarks in the world."""
    map_rmse: float | None = None
    """RMSE of the mapped landmarks' final positions [m] (``None`` when none is mapped)."""
    robot_rmse: float | None = None
    """RMSE of the estimated robot position over ``k = 0 … N`` [m]."""
    landmark_nees: float | None = None
    """Final NEES of the mapped landmarks jointly (χ² with ``2·mapped`` degrees of freedom)."""
    path_length: float | None = None
    """Length of the true path [m]."""
    final_world_uncertainty: float | None = None
    """``trace(P_N|N)`` plus ``2·prior_std²`` for each landmark not mapped
    (:func:`~activeslam.metrics.world_uncertainty`)."""
    world_error: float | None = None
    """The final squared error of every landmark's position against the truth, an unmapped
    one at ``2·prior_std²`` (:func:`~activeslam.metrics.world_error`; ``None`` with the two
    below when read back from a store older than schema version 8, which did not keep them)."""
    steps_to_90: int | None = None
    """The first step at which 90 % of the world's landmarks were mapped (``None`` if never)."""
    distance_to_90: float | None = None
    """The distance [m] travelled by then (``None`` if never)."""
    series: dict[str, list[Any]] = field(default_factory=dict)
    """The per-step series that studies keep (:data:`~activeslam.observers.KEPT_SERIES`),
    by name: each a list of one number (``None`` where not finite) per step ``k = 0 … N``.
    A series is missing when read back from a store that did not keep it."""

    @property
    def mapped_per_step(self) -> list[int]:
        """Landmarks in the belief at each step ``k = 0 … N`` (empty when read back from a
        store older than schema version 6, which did not keep them)."""
        counts: list[int] = self.series.get("mapped_per_step", [])
        return counts

    @property
    def median_decision_seconds(self) -> float:
        """Median time of one decision."""
        return float(np.median(self.decision_seconds))

    @property
    def final_objective(self) -> float | None:
        """The run's own objective on ``P_N|N``."""
        return self.final_objectives.get(self.spec.objective)

    def world_metrics(self) -> dict[str, float | int | None]:
        """The whole-world metrics by name (:data:`activeslam.metrics.METRICS`)."""
        return {name: getattr(self, name) for name in METRICS}

    def result(self) -> dict[str, Any]:
        """The deterministic part of the outcome (no timings, no worker): equal for equal keys."""
        return {
            "status": "ok",
            "final_trace": self.final_trace,
            "final_trace_per_state": self.final_trace_per_state,
            "trace_per_state": self.trace_per_state,
            "final_objectives": self.final_objectives,
            "states": self.states,
            "nodes": self.nodes,
            "regret": self.regret,
            "series": self.series,
        } | self.world_metrics()


@dataclass(frozen=True)
class RunFailure:
    """A run that raised: its error is the outcome, and the study goes on."""

    spec: RunSpec
    error: str
    """``Type: message`` of the exception."""
    traceback: str = ""
    seconds: float = 0.0
    worker: str = field(default="", compare=False)

    def result(self) -> dict[str, Any]:
        """The deterministic part of the outcome."""
        return {"status": "failed", "error": self.error}


Outcome = RunSummary | RunFailure


def _finite(value: float) -> float | None:
    return value if math.isfinite(value) else None


def _plain_objectives(registry: Registry) -> list[str]:
    """Registered objectives that need no option (those are the ones a run can evaluate)."""
    return [
        name
        for name, entry in sorted(registry.components("objective").items())
        if not any(option.required for option in entry.spec.options())
    ]


def full_run(spec: RunSpec, registry: Registry | None = None) -> Run:
    """The whole :class:`~activeslam.simulate.Run` of a spec (for figures)."""
    scenario = spec.load_scenario(registry)
    planner = (registry or default_registry()).create(
        "planner", spec.planner, **spec.planner_options(registry)
    )
    observers = [RegretRecorder(spec.regret_horizon)] if spec.regret_horizon else []
    return simulate(scenario, planner, steps=spec.steps, seed=spec.seed, observers=observers)


def run_spec(spec: RunSpec, registry: Registry | None = None) -> RunSummary:
    """Run one spec; errors propagate (see :func:`attempt` for the form studies use)."""
    registry = registry or default_registry()
    started = time.perf_counter()
    run = full_run(spec, registry)
    cov = run.final_belief.cov
    world = run.world_metrics()
    objectives = {
        name: _finite(float(registry.create("objective", name)(cov))) for name in _plain_objectives(registry)
    }
    return RunSummary(
        spec=spec,
        final_trace=run.final_trace,
        final_trace_per_state=run.final_trace_per_state,
        trace_per_state=(run.trace / run.states).tolist(),
        decision_seconds=run.planning_seconds.tolist(),
        final_objectives=objectives,
        states=int(run.states[-1]),
        seconds=time.perf_counter() - started,
        worker=worker_name(),
        true_poses=run.true_poses.tolist(),
        est_poses=run.est_poses.tolist(),
        nodes=run.nodes.tolist(),
        regret=None if run.regret is None else [r.to_dict() for r in run.regret],
        mapped=run.mapped,
        landmarks=run.num_landmarks,
        map_rmse=world["map_rmse"],
        robot_rmse=world["robot_rmse"],
        landmark_nees=world["landmark_nees"],
        path_length=world["path_length"],
        final_world_uncertainty=world["final_world_uncertainty"],
        world_error=world["world_error"],
        steps_to_90=run.steps_to_90,
        distance_to_90=world["distance_to_90"],
        series=run.kept_series(),
    )


class RunTimeout(BaseException):
    """Raised in a run that is over its time limit (a ``BaseException``, so that a plugin's
    ``except Exception`` does not swallow it)."""


def timed_out(spec: RunSpec, limit: float, seconds: float, worker: str = "") -> RunFailure:
    """The failure of a run stopped at its time limit of ``limit`` seconds."""
    return RunFailure(
        spec=spec,
        error=f"RunTimeout: the run was stopped after {seconds:.3g} s "
        f"(limit {limit:g} s of --run-timeout or the sweep's timeout)",
        seconds=seconds,
        worker=worker or worker_name(),
    )


def attempt(
    spec: RunSpec, limit: float | None = None, *, catching: type[BaseException] = BaseException
) -> Outcome:
    """Run one spec in a worker process, as studies do: BLAS pinned to one thread, and
    whatever the run raises, ``SystemExit`` and ``KeyboardInterrupt`` included, recorded
    as a :class:`RunFailure` (top-level, so executors can ship it; ``catching=Exception``
    lets the others through, for a run in the driver). With ``limit``, a run
    still running after ``limit`` seconds is interrupted (see :func:`time_limit`)."""
    pin_blas_threads()
    started = time.perf_counter()
    try:
        with time_limit(limit):
            return outcome_of(spec, catching=catching)
    except RunTimeout:
        assert limit is not None
        return timed_out(spec, limit, time.perf_counter() - started)


def outcome_of(spec: RunSpec, *, catching: type[BaseException] = Exception) -> Outcome:
    """:func:`run_spec`, with an exception of type ``catching`` recorded as a :class:`RunFailure`
    (:class:`RunTimeout` is let through to :func:`attempt`)."""
    started = time.perf_counter()
    try:
        return run_spec(spec)
    except RunTimeout:
        raise
    except catching as exc:
        return RunFailure(
            spec=spec,
            error=f"{type(exc).__name__}: {exc}",
            traceback=traceback.format_exc(),
            seconds=time.perf_counter() - started,
            worker=worker_name(),
        )


@contextmanager
def time_limit(limit: float | None) -> Iterator[None]:
    """Raise :class:`RunTimeout` in this thread once ``limit`` seconds have passed
    (``None``: no limit). It interrupts Python code only: a call into compiled code that
    never returns is not interrupted (the local pool kills such a worker instead)."""
    if limit is None:
        yield
        return
    thread = threading.get_ident()
    guard = threading.Lock()
    armed = [True]

    def interrupt() -> None:
        with guard:
            if armed[0]:
                exception = ctypes.py_object(RunTimeout)
                ctypes.pythonapi.PyThreadState_SetAsyncExc(ctypes.c_ulong(thread), exception)

    timer = threading.Timer(limit, interrupt)
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        with guard:  # after this, the timer cannot interrupt: a RunTimeout it raised is raised here
            armed[0] = False
        timer.cancel()


def pin_blas_threads() -> None:
    """Limit every BLAS and OpenMP pool loaded in this process to one thread.

    Workers run one run per core; a BLAS pool per worker would oversubscribe the cores,
    and a different thread count may change the last bits of a result. Called before each
    run, so libraries loaded late are pinned too.
    """
    from threadpoolctl import threadpool_limits

    threadpool_limits(limits=1)
