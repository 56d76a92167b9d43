"""The closed loop: truth, noise, sensing, filter and planner, step by step.

One step: the planner picks ``u_k`` from the belief at ``k``; the truth moves with
``u_k``; the sensor observes from the new true pose; the filter predicts with ``u_k`` and
updates. Noise is drawn from the seed before the loop, the same whatever the planner
does (common random numbers), so planners compare pair by pair on one seed.

What a run records of each step is up to its observers (:mod:`activeslam.observers`):
the standard series of every run, and any the caller adds.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from tqdm.auto import tqdm

from . import metrics
from .belief import Belief
from .ekf import SlamEKF
from .errors import ConfigurationError, FilterError
from .models import Array, IntArray
from .observers import STANDARD_SERIES, Observer, RunStart, Step, checked_observers, collected, json_series
from .planning import Planner, PlanningProblem, PlanResult, start_run
from .scenario import Scenario

if TYPE_CHECKING:
    from .lookahead_value import DecisionRegret

PROCESS_STREAM = 0
"""The random stream of a run's process noise, the true motion's (derived from the seed alone)."""
SENSOR_STREAM = 1
"""The random stream of a run's measurement noise (derived from the seed alone)."""
PLANNER_STREAM = 2
"""The random stream a stochastic planner draws from (derived from the seed alone)."""


@dataclass(frozen=True, eq=False)
class Run:
    """The record of one closed-loop run (index ``k = 0 … N``)."""

    scenario: str
    planner: str
    seed: int
    controls: Array
    """``(N, control_dim)`` controls applied."""
    control_indices: IntArray
    """``(N,)`` their rows in ``U``; ``-1`` for a control of the box that is no row of ``U``."""
    planning_seconds: Array
    """``(N,)`` time of each decision."""
    nodes: IntArray
    """``(N,)`` predicted filter steps each decision evaluated (its ``PlanResult.nodes``)."""
    landmarks: Array
    """``(m, 2)`` true landmark positions."""
    final_belief: Belief
    series: Mapping[str, Any] = field(default_factory=lambda: MappingProxyType({}))
    """What the run's observers recorded, by name (:mod:`activeslam.observers`): the
    standard per-step series (:data:`~activeslam.observers.STANDARD_SERIES`), read also
    as the attributes below, and those of the observers passed to :func:`simulate`."""
    prior_std: float = metrics.DEFAULT_PRIOR_STD
    """The scenario's ``[world] prior_std`` [m], for :attr:`final_world_uncertainty` and
    :attr:`world_error`."""

    @property
    def true_poses(self) -> Array:
        """``(N+1, 3)`` true poses."""
        return np.asarray(self.series["true_poses"])

    @property
    def est_poses(self) -> Array:
        """``(N+1, 3)`` estimated poses."""
        return np.asarray(self.series["est_poses"])

    @property
    def robot_covs(self) -> Array:
        """``(N+1, 3, 3)`` pose covariance blocks."""
        return np.asarray(self.series["robot_covs"])

    @property
    def trace(self) -> Array:
        """``(N+1,)`` ``trace(P_k|k)``."""
        return np.asarray(self.series["trace"])

    @property
    def states(self) -> IntArray:
        """``(N+1,)`` number of states ``M`` at each step."""
        return np.asarray(self.series["states"])

    @property
    def mapped_per_step(self) -> IntArray:
        """``(N+1,)`` landmarks in the belief at each step ``k = 0 … N``: how the map grew,
        for coverage over time."""
        return np.asarray(self.series["mapped_per_step"])

    @property
    def travelled(self) -> Array:
        """``(N+1,)`` distance [m] travelled along the true path by each step ``k = 0 … N``."""
        return np.asarray(self.series["travelled"])

    @property
    def world_uncertainty_per_step(self) -> Array:
        """``(N+1,)`` :func:`~activeslam.metrics.world_uncertainty` at each step."""
        return np.asarray(self.series["world_uncertainty_per_step"])

    @property
    def world_error_per_step(self) -> Array:
        """``(N+1,)`` :func:`~activeslam.metrics.world_error` at each step."""
        return np.asarray(self.series["world_error_per_step"])

    @property
    def regret(self) -> tuple[DecisionRegret, ...] | None:
        """Greedy's regret at each decision, for a run observed by a
        :class:`~activeslam.lookahead_value.RegretRecorder`, else ``None``."""
        found: tuple[DecisionRegret, ...] | None = self.series.get("regret")
        return found

    def kept_series(self) -> dict[str, list[Any]]:
        """The standard series that studies keep
        (:data:`~activeslam.observers.KEPT_SERIES`), JSON-ready."""
        return {kind.name: json_series(self.series[kind.name]) for kind in STANDARD_SERIES if kind.kept}

    @property
    def final_trace(self) -> float:
        """``trace(P_N|N)``, the paper's objective."""
        return float(self.trace[-1])

    @property
    def final_trace_per_state(self) -> float:
        """``trace(P_N|N) / M``, Table I's figure."""
        return float(self.trace[-1] / self.states[-1])

    @property
    def mapped(self) -> int:
        """Landmarks in the final belief."""
        return len(self.final_belief.landmark_ids)

    @property
    def num_landmarks(self) -> int:
        """Landmarks in the metrics."""
        return int(self.landmarks.shape[0])

    @property
    def map_rmse(self) -> float:
        """RMSE of the mapped landmarks' final positions [m] (NaN when none is mapped)."""
        return metrics.map_rmse(self.final_belief, self.landmarks)

    @property
    def robot_rmse(self) -> float:
        """RMSE of the estimated robot position over ``k = 0 … N`` [m]."""
        return metrics.robot_rmse(self.est_poses, self.true_poses)

    @property
    def landmark_nees(self) -> float:
        """Final NEES of the mapped landmarks jointly (χ² with ``2·mapped`` degrees of freedom)."""
        return metrics.landmark_nees(self.final_belief, self.landmarks)

    @property
    def landmark_nees_dof(self) -> int:
        """The degrees of freedom of :attr:`landmark_nees`: two per mapped landmark."""
        return 2 * self.mapped

    @property
    def path_length(self) -> float:
        """Length of the true path [m]."""
        return metrics.path_length(self.true_poses)

    @property
    def final_world_uncertainty(self) -> float:
        """``trace(P_N|N)`` plus ``2·prior_std²`` for each landmark not mapped."""
        return metrics.world_uncertainty(self.final_belief, self.num_landmarks, self.prior_std)

    @property
    def world_error(self) -> float:
        """The final squared error of every landmark's position against the truth, an
        unmapped one at ``2·prior_std²`` [m²] (:func:`~activeslam.metrics.world_error`): the
        truth's counterpart of :attr:`final_world_uncertainty`."""
        return metrics.world_error(self.final_belief, self.landmarks, self.prior_std)

    @property
    def steps_to_90(self) -> int | None:
        """The first step at which 90 % of the world's landmarks were mapped (``None`` if never)."""
        return metrics.steps_to_90(self.mapped_per_step, self.num_landmarks)

    @property
    def distance_to_90(self) -> float | None:
        """The distance [m] travelled by :attr:`steps_to_90` (``None`` if never)."""
        return metrics.distance_to_90(self.mapped_per_step, self.true_poses, self.num_landmarks)

    def world_metrics(self) -> dict[str, float | int | None]:
        """The whole-world metrics by name (``None`` where not finite or never reached), as
        JSON and stores keep them."""
        values: dict[str, float | int | None] = {
            "mapped": self.mapped,
            "landmarks": self.num_landmarks,
            "steps_to_90": self.steps_to_90,
        }
        for name in metrics.MEASURES:
            value = getattr(self, name)
            values[name] = None if value is None or not math.isfinite(value) else float(value)
        return values

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready record of the run."""
        return {
            "scenario": self.scenario,
            "planner": self.planner,
            "seed": self.seed,
            "steps": int(self.controls.shape[0]),
            "controls": self.controls.tolist(),
            "control_indices": self.control_indices.tolist(),
            "trace": self.trace.tolist(),
            "final_trace": self.final_trace,
            "final_trace_per_state": self.final_trace_per_state,
            "states": int(self.states[-1]),
            "true_poses": self.true_poses.tolist(),
            "est_poses": self.est_poses.tolist(),
            "planning_seconds": self.planning_seconds.tolist(),
            "nodes": self.nodes.tolist(),
            "final_belief": self.final_belief.summary(),
            **self.world_metrics(),
            **self.kept_series(),
            "regret": None if self.regret is None else [r.to_dict() for r in self.regret],
        }


def noise_factor(cov: Array) -> Array:
    """``L`` with ``L Lᵀ = cov`` for a PSD ``cov`` (zero variances allowed)."""
    eigenvalues, eigenvectors = np.linalg.eigh(cov)
    return np.asarray(eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None)))


def control_index(result: PlanResult, problem: PlanningProblem, planner: str) -> int:
    """Row of ``U`` that the planner chose, ``-1`` for a control inside the problem's box
    that is no row of ``U`` (a continuous planner's); a clear error for any other."""
    control = np.asarray(result.control)
    matches = np.flatnonzero(np.all(problem.controls == control, axis=-1))
    if matches.size:
        return int(matches[0])
    if control.ndim == 1 and problem.in_box(control):
        return -1
    where = "U" if problem.box is None else "U nor in its box [controls] lower/upper"
    raise ConfigurationError(
        f"planner {planner!r} returned control {control.tolist()}, which is not in the control set {where}"
    )


def observations(scenario: Scenario, pose: Array, noise: Array) -> dict[int, Array]:
    """What the sensor reports from the true ``pose``: ``{id: z}`` for each visible landmark,
    with ``noise`` (``(m, obs_dim)``) added when the scenario's truth is noisy."""
    sensor, landmarks = scenario.sensor, scenario.landmarks
    z = sensor.observe(pose, landmarks)
    if scenario.truth_noise:
        z = z + noise
    return {int(i): z[i] for i in np.flatnonzero(sensor.visible(pose, landmarks))}


def initial_belief(scenario: Scenario, seed: int = 0) -> Belief:
    """The belief at ``k = 0`` of a run with ``seed``: what a planner sees first."""
    _, sensor_noise = draw_noise(scenario, 0, seed)
    return initial_filter(scenario, observations(scenario, scenario.pose, sensor_noise[0])).belief


def initial_filter(scenario: Scenario, first_observations: dict[int, Array]) -> SlamEKF:
    """The filter at ``k = 0``: the scenario's ``[belief]`` exactly, or else the true pose
    with ``pose_std`` and the landmarks of ``first_observations`` added."""
    if scenario.belief is not None:
        return SlamEKF(scenario.belief, scenario.motion, scenario.sensor, scenario.filter)
    ekf = SlamEKF(
        Belief.for_robot(scenario.pose, np.diag(scenario.pose_std**2)),
        scenario.motion,
        scenario.sensor,
        scenario.filter,
    )
    ekf.update(first_observations)
    return ekf


def draw_noise(scenario: Scenario, steps: int, seed: int) -> tuple[Array, Array]:
    """The run's noise, fixed by the seed alone: common random numbers for every planner.

    Returns process noise ``(steps, noise_dim)`` and sensor noise ``(steps + 1, m,
    obs_dim)`` for every landmark at every step, seen or not.
    """
    motion, sensor = scenario.motion, scenario.sensor
    process_rng, sensor_rng = run_stream(seed, PROCESS_STREAM), run_stream(seed, SENSOR_STREAM)
    process = process_rng.standard_normal((steps, motion.noise_dim)) @ noise_factor(motion.noise_cov).T
    sensed = (
        sensor_rng.standard_normal((steps + 1, scenario.num_landmarks, sensor.obs_dim))
        @ noise_factor(sensor.noise_cov).T
    )
    return process, sensed


def run_stream(seed: int, stream: int) -> np.random.Generator:
    """Random stream ``stream`` of the run with ``seed`` (child ``stream`` of its seed sequence)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(stream,)))


@contextmanager
def at_step(k: int) -> Iterator[None]:
    """Prefix a :class:`FilterError` raised inside with ``step k:``."""
    try:
        yield
    except FilterError as exc:
        raise FilterError(f"step {k}: {exc}") from None


def simulate(
    scenario: Scenario,
    planner: Planner,
    *,
    steps: int | None = None,
    seed: int = 0,
    progress: bool = False,
    observers: Sequence[Observer] = (),
) -> Run:
    """Run ``planner`` in closed loop on ``scenario`` for ``steps`` (default: the scenario's).

    The same ``seed`` gives the same run, bit for bit apart from timings. The planner runs
    as a private copy, made ready by :func:`~activeslam.planning.start_run` (a
    :class:`~activeslam.planning.StochasticPlanner` is handed its own stream of the seed,
    a :class:`~activeslam.planning.StartingPlanner` starts its run).

    Parameters
    ----------
    scenario
        Models, truth, landmarks, the control set ``U`` and the run length.
    planner
        Chooses each control from the belief and the steps left.
    steps
        The run length ``N`` (default: the scenario's ``[run] steps``); with ``[run]
        max_distance`` the run ends earlier, at the first step whose true path length
        reaches it.
    seed
        Fixes the run's noise (common random numbers: the same for every planner) and a
        stochastic planner's stream.
    progress
        Show a progress bar (tqdm) over the steps.
    observers
        Watch the run besides the standard series (:mod:`activeslam.observers`): e.g.
        ``OnStep(callback)``, called with the belief at every ``k = 0 … N``, or
        :class:`~activeslam.lookahead_value.RegretRecorder`, greedy's regret at every
        decision. What they record is in :attr:`Run.series` by name.

    Returns
    -------
    Run
        The record of the run.

    Raises
    ------
    ConfigurationError
        If ``planner`` is not a :class:`~activeslam.planning.Planner`, ``steps`` or
        ``seed`` is not a valid integer, an observer is no
        :class:`~activeslam.observers.Observer`, two observers record a series of one name,
        or the planner returns a control not in ``U``.
    FilterError
        If a filter step would leave an invalid estimate; the message names the step ``k``
        it would have produced.
    """
    if not isinstance(planner, Planner):
        raise ConfigurationError(
            f"planner must be a Planner (build one by name with activeslam.get_planner), got {planner!r}"
        )
    horizon = scenario.steps if steps is None else steps
    if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
        raise ConfigurationError(f"steps must be a positive integer, got {horizon!r}")
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigurationError(f"seed must be a non-negative integer, got {seed!r}")
    watching = (*(kind() for kind in STANDARD_SERIES), *checked_observers(observers))
    chooser = copy.deepcopy(planner)
    motion, problem = scenario.motion, scenario.problem
    start_run(chooser, problem, run_stream(seed, PLANNER_STREAM))
    process_noise, sensor_noise = draw_noise(scenario, horizon, seed)

    truth = scenario.pose.copy()
    with at_step(0):
        ekf = initial_filter(scenario, observations(scenario, truth, sensor_noise[0]))
    controls, indices, seconds, nodes = [], [], [], []
    started_run = RunStart(scenario, problem, chooser, horizon, seed)
    for observer in watching:
        observer.start(started_run)

    def record(k: int) -> None:
        step = Step(k, horizon - k, ekf.belief, truth)
        for observer in watching:
            observer.observe(step)

    record(0)
    distance = 0.0  # travelled along the true path, for the scenario's max_distance
    name = getattr(chooser, "name", type(chooser).__name__)
    for k in tqdm(
        range(horizon), desc=f"{scenario.name} · {name}", unit="step", disable=not progress, leave=False
    ):
        started = time.perf_counter()
        result = chooser.plan(ekf.belief, horizon - k, problem)
        seconds.append(time.perf_counter() - started)
        index = control_index(result, problem, name)
        nodes.append(int(result.nodes))
        u = problem.controls[index] if index >= 0 else np.array(result.control, dtype=float)
        previous, truth = truth, motion.step(truth, u, process_noise[k] if scenario.truth_noise else None)
        with at_step(k + 1):
            ekf.predict(u)
            ekf.update(observations(scenario, truth, sensor_noise[k + 1]))
        controls.append(u)
        indices.append(index)
        distance += float(np.hypot(*(truth[:2] - previous[:2])))
        record(k + 1)
        if scenario.max_distance is not None and distance >= scenario.max_distance:
            break

    return Run(
        scenario=scenario.name,
        planner=name,
        seed=seed,
        controls=np.array(controls),
        control_indices=np.array(indices, dtype=int),
        planning_seconds=np.array(seconds),
        nodes=np.array(nodes, dtype=np.int64),
        landmarks=scenario.landmarks.copy(),
        final_belief=ekf.belief,
        series=MappingProxyType(collected(watching)),
        prior_std=scenario.prior_std,
    )
