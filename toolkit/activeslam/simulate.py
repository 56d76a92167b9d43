"""The closed loop: truth, noise, sensing, filter and planner, step by step.

One step (:class:`ClosedLoop`): the planner picks ``u_k`` from the belief at ``k``; the truth moves with
``u_k``; the sensor observes from the new true pose; the filter predicts with ``u_k`` and
updates. Noise comes from the seed alone (:class:`RunNoise`), the same whatever the
planner does (common random numbers), so planners compare pair by pair on one seed.

What a run records of each step is up to its observers (:mod:`activeslam.observers`):
the standard series of every run, and any the caller adds.
"""

from __future__ import annotations

import copy
import math
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from types import MappingProxyType
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike
from tqdm.auto import tqdm

from . import metrics
from .association import CLUTTER, DROPPED, NEW, AssociationSettings, StepAssociation, counted
from .belief import Belief
from .ekf import SlamEKF
from .errors import ConfigurationError, ControlError, FilterError, ObservationError
from .models import DEFAULT_SAMPLE_TIME, Array, ClutteredSensor, IntArray, sample_time_of
from .observers import STANDARD_SERIES, Observer, RunStart, Step, checked_observers, collected, json_series
from .planning import Planner, PlanningProblem, PlanResult, ProblemCheckingPlanner, start_run
from .scenario import Scenario
from .trajectories import TrajectoryFiles, write_trajectories

if TYPE_CHECKING:
    from .lookahead_value import DecisionRegret

PROCESS_STREAM = 0
"""The random stream of a run's process noise, the true motion's (derived from the seed alone)."""
SENSOR_STREAM = 1
"""The random stream of a run's measurement noise (derived from the seed alone)."""
PLANNER_STREAM = 2
"""The random stream a stochastic planner draws from (derived from the seed alone)."""
CLUTTER_STREAM = 3
"""The random stream of a run's missed detections, false alarms and the order in which the
filter receives a step's measurements under an association other than ``known`` (derived
from the seed alone; nothing is drawn from it by a run with the defaults, so their noise
is the same with or without it)."""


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
    sample_time: float = DEFAULT_SAMPLE_TIME
    """The time of one step [s] (:func:`~activeslam.models.sample_time_of` the scenario's
    motion model), for the timestamps of :meth:`write_tum`."""
    association: str = "known"
    """The scenario's ``[association] method``."""
    measurements: tuple[StepAssociation, ...] = ()
    """Every step's measurements as the filter received them, their sources and the
    filter's decisions (:class:`~activeslam.association.StepAssociation`), ``k = 0 … N``:
    recorded under an association other than ``known``, and on request
    (``record_measurements``) under ``known``; else empty."""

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
        """True landmarks in the final belief (a spurious one, :attr:`spurious`, is not one)."""
        return metrics.mapped_count(self.final_belief, self.num_landmarks)

    @property
    def spurious(self) -> int:
        """Landmarks in the final belief that are no landmark of the world (made of a false
        alarm, or a second copy of a mapped one): their ids are at or above
        :attr:`num_landmarks`. Always 0 under ``known`` association."""
        return len(self.final_belief.landmark_ids) - self.mapped

    @property
    def association_counts(self) -> dict[str, int]:
        """The run's association counts (:func:`~activeslam.association.counted`):
        ``correct``, ``wrong``, ``new``, ``spurious``, ``dropped``, counted from
        :attr:`measurements` (all zero for a run that kept none: ``known`` association
        without ``record_measurements``)."""
        return counted(self.measurements, self.num_landmarks)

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

    def write_tum(self, folder: str | Path) -> TrajectoryFiles:
        """Write the estimated and true paths in the TUM format, which ``evo`` reads, and
        the final landmark estimates beside their truth as CSV, into ``folder``
        (:func:`~activeslam.trajectories.write_trajectories`, poses stamped ``k ·``
        :attr:`sample_time`).

        Returns
        -------
        TrajectoryFiles
            The paths written: ``estimated.tum``, ``true.tum`` and ``landmarks.csv``.
        """
        return write_trajectories(self, folder, self.sample_time)

    def to_dict(self, *, measurements: bool = False) -> dict[str, Any]:
        """A JSON-ready record of the run; with its ``association`` counts where it kept
        its measurements (always under an association other than ``known``), and with
        ``measurements`` every step's
        (:meth:`StepAssociation.to_dict <activeslam.association.StepAssociation.to_dict>`)."""
        extra: dict[str, Any] = {}
        if self.association != "known" or self.measurements:
            extra["association"] = {"method": self.association, **self.association_counts}
        if measurements:
            extra["measurements"] = [step.to_dict() for step in self.measurements]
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
        } | extra


def noise_factor(cov: Array) -> Array:
    """``L`` with ``L Lᵀ = cov`` for a PSD ``cov`` (zero variances allowed)."""
    eigenvalues, eigenvectors = np.linalg.eigh(cov)
    return np.asarray(eigenvectors * np.sqrt(np.clip(eigenvalues, 0.0, None)))


def checked_planner(planner: Any) -> Planner:
    """``planner`` if it is a :class:`~activeslam.planning.Planner`, else a
    :class:`ConfigurationError`."""
    if not isinstance(planner, Planner):
        raise ConfigurationError(
            f"planner must be a Planner (build one by name with activeslam.get_planner), got {planner!r}"
        )
    return planner


def sensed(scenario: Scenario, pose: Array, noise: Array | None) -> tuple[list[int], Array]:
    """What the sensor reports from the true ``pose``: the ids of the visible landmarks,
    ascending, and their ``z`` (``(seen, obs_dim)``), with ``noise`` (``(m, obs_dim)``)
    added, ``None`` when the scenario's truth is exact.

    The sensor model's output is checked here, where it comes in: an
    :class:`ObservationError` names a seen landmark whose ``z`` is not finite.
    """
    sensor, landmarks = scenario.sensor, scenario.landmarks
    z = sensor.observe(pose, landmarks)
    if z.shape != (landmarks.shape[0], sensor.obs_dim):
        raise ObservationError(
            f"sensor {sensor.name!r} observed {landmarks.shape[0]} landmarks as an array of shape "
            f"{z.shape}, not ({landmarks.shape[0]}, {sensor.obs_dim})"
        )
    if noise is not None:
        z = z + noise
    seen = np.flatnonzero(sensor.visible(pose, landmarks))
    z = z[seen]
    finite = np.isfinite(z).all(axis=1)
    if not finite.all():
        landmark, row = seen[~finite][0], z[~finite][0]
        raise ObservationError(f"observation of landmark {landmark} must be finite, got {row.tolist()}")
    return seen.tolist(), z


def received(
    scenario: Scenario, pose: Array, noise: Array | None, rng: np.random.Generator
) -> tuple[IntArray, Array]:
    """What the filter receives from the true ``pose``: :func:`sensed`'s measurements less
    the missed detections, with the false alarms (:attr:`Scenario.clutter
    <activeslam.scenario.Scenario.clutter>`), as ``(sources, z)``: the landmark that made
    each (:data:`CLUTTER` for a false alarm) and ``(n, obs_dim)``. Under ``known``
    association in ascending source order, false alarms last; else in an order drawn from
    ``rng`` (the filter knows no label). ``rng`` is drawn from only for what the scenario has."""
    seen, z = sensed(scenario, pose, noise)
    sources = np.array(seen, dtype=np.int64)
    rate, detection = scenario.clutter
    if detection < 1.0:
        detected = rng.random(sources.shape[0]) < detection
        sources, z = sources[detected], z[detected]
    sensor = scenario.sensor
    if rate > 0.0 and isinstance(sensor, ClutteredSensor):
        alarms = np.asarray(sensor.false_alarms(rng, int(rng.poisson(rate))), dtype=np.float64)
        if alarms.ndim != 2 or alarms.shape[1] != scenario.sensor.obs_dim or not np.isfinite(alarms).all():
            raise ObservationError(
                f"sensor {scenario.sensor.name!r} made false alarms that are no finite "
                f"(count, {scenario.sensor.obs_dim}) array"
            )
        sources = np.concatenate([sources, np.full(alarms.shape[0], CLUTTER, dtype=np.int64)])
        z = np.concatenate([z, alarms])
    if not scenario.association.known:
        order = rng.permutation(sources.shape[0])
        sources, z = sources[order], z[order]
    return sources, z


def filtered(
    ekf: SlamEKF,
    k: int,
    sources: IntArray,
    z: Array,
    settings: AssociationSettings,
    landmarks: int,
    record: bool = True,
) -> StepAssociation | None:
    """Update ``ekf`` with step ``k``'s measurements (:func:`received`) as ``settings``
    say, and what became of each (under ``known`` only with ``record``, else ``None``).

    ``known``: the landmarks' own measurements by their ids (:data:`NEW` for a landmark's
    first, which adds it), false alarms dropped. Else the
    filter associates (:meth:`SlamEKF.associate`) without the sources; they only name the
    landmarks it creates: the true landmark's id when it is not yet mapped, else the next
    spurious id (``landmarks`` and up), so that the metrics score each landmark of the
    map against the one it is of.
    """
    mapped = ekf.landmark_ids
    if settings.known:
        # false alarms come last under known association: none when the last is a landmark's
        real = sources >= 0 if sources.size and sources[-1] == CLUTTER else None
        ids = sources.tolist() if real is None else sources[real].tolist()
        ekf.update_checked(ids, z if real is None else z[real])
        if not record:
            return None
        known = set(mapped)
        created = np.array([i for i in ids if i not in known], dtype=np.int64)
        first_seen = np.isin(sources, created)
        decisions = np.where(sources >= 0, np.where(first_seen, NEW, sources), DROPPED)
        return StepAssociation(k, z, sources, decisions, created)
    decisions = ekf.associate(z, settings)
    spurious = max((i + 1 for i in mapped if i >= landmarks), default=landmarks)
    taken, new_ids = set(mapped), []
    for source in sources[decisions == NEW].tolist():
        if source == CLUTTER or source in taken:
            source, spurious = spurious, spurious + 1
        taken.add(source)
        new_ids.append(source)
    ekf.update_associated(z, decisions, new_ids)
    named, matched = decisions.copy(), decisions >= 0
    named[matched] = np.array(mapped, dtype=np.int64)[decisions[matched]]
    return StepAssociation(k, z, sources, named, np.array(new_ids, dtype=np.int64))


MAX_MAP_LANDMARKS = 5000
"""Most landmarks a run's map may be expected to reach: a covariance of 10 003 states is
800 MB, and each update's cost grows with its square."""


def check_map_growth(scenario: Scenario, steps: int) -> None:
    """:class:`ConfigurationError` if, under an association other than ``known``, the
    world's landmarks and the false alarms expected over ``steps`` (each may join the map:
    there is no removal, as in Bailey's simulator) exceed :data:`MAX_MAP_LANDMARKS`."""
    rate = scenario.clutter[0]
    expected = scenario.num_landmarks + rate * (steps + 1)
    if not scenario.association.known and expected > MAX_MAP_LANDMARKS:
        raise ConfigurationError(
            f"clutter_rate {rate:g} over {steps} steps may add {rate * (steps + 1):,.0f} spurious "
            f"landmarks to the {scenario.num_landmarks} of the world (a false alarm far from the map "
            f"joins it), beyond the {MAX_MAP_LANDMARKS:,} a map may hold; shorten the run or lower the rate"
        )


def initial_belief(scenario: Scenario, seed: int = 0) -> Belief:
    """The belief at ``k = 0`` of a run with ``seed``: what a planner sees first."""
    first = RunNoise(scenario, 0, seed).sensor() if scenario.truth_noise else None
    ekf, _ = initial_filter(
        scenario, *received(scenario, scenario.pose, first, run_stream(seed, CLUTTER_STREAM))
    )
    return ekf.belief


def initial_filter(
    scenario: Scenario, sources: IntArray, z: Array, record: bool = True
) -> tuple[SlamEKF, StepAssociation | None]:
    """The filter at ``k = 0`` and what became of its measurements (as :func:`filtered`
    records it): the scenario's ``[belief]`` exactly (every measurement unused), or else
    the true pose with ``pose_std`` and the landmarks of the measurements (``sources``,
    ``z``: :func:`received`) added, as :func:`filtered` adds them."""
    if scenario.belief is not None:
        ekf = SlamEKF(scenario.belief, scenario.motion, scenario.sensor, scenario.filter)
        unused = np.full(sources.shape[0], DROPPED, dtype=np.int64)
        return ekf, StepAssociation(0, z, sources, unused, np.zeros(0, dtype=np.int64))
    ekf = SlamEKF(
        Belief.for_robot(scenario.pose, np.diag(scenario.pose_std**2)),
        scenario.motion,
        scenario.sensor,
        scenario.filter,
    )
    return ekf, filtered(ekf, 0, sources, z, scenario.association, scenario.num_landmarks, record)


class RunNoise:
    """The run's noise, fixed by the seed alone: common random numbers for every planner.

    The process noise of every step is drawn at once, ``(steps, noise_dim)``: no more than
    the controls the run records. The sensor noise, ``(m, obs_dim)`` for every landmark at
    every step, seen or not, is drawn step by step as it is used (:meth:`sensor`), so a
    run of many steps in a large world never holds it whole; the numbers are those of
    drawing ``(steps + 1, m, obs_dim)`` at once, in the same order from the same stream.
    """

    def __init__(self, scenario: Scenario, steps: int, seed: int) -> None:
        motion, sensor = scenario.motion, scenario.sensor
        self.process = (
            run_stream(seed, PROCESS_STREAM).standard_normal((steps, motion.noise_dim))
            @ noise_factor(motion.noise_cov).T
        )
        """``(steps, noise_dim)`` the process noise of each step."""
        self._sensor_rng = run_stream(seed, SENSOR_STREAM)
        self._sensor_factor = noise_factor(sensor.noise_cov).T
        self._sensor_shape = (scenario.num_landmarks, sensor.obs_dim)

    def sensor(self) -> Array:
        """``(m, obs_dim)`` the sensor noise of the next step (``k = 0`` first)."""
        return np.asarray(self._sensor_rng.standard_normal(self._sensor_shape) @ self._sensor_factor)


def draw_noise(scenario: Scenario, steps: int, seed: int) -> tuple[Array, Array]:
    """The whole noise of a run of ``steps`` with ``seed`` at once (:class:`RunNoise`):
    process noise ``(steps, noise_dim)`` and sensor noise ``(steps + 1, m, obs_dim)``."""
    noise = RunNoise(scenario, steps, seed)
    return noise.process, np.array([noise.sensor() for _ in range(steps + 1)])


def run_stream(seed: int, stream: int) -> np.random.Generator:
    """Random stream ``stream`` of the run with ``seed`` (child ``stream`` of its seed sequence)."""
    return np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(stream,)))


class AtStep:
    """Prefix a :class:`FilterError` raised inside with ``step k:`` (a class: entered every step)."""

    __slots__ = ("k",)

    def __init__(self, k: int) -> None:
        self.k = k

    def __enter__(self) -> None:
        """Nothing to do."""

    def __exit__(self, kind: type[BaseException] | None, error: BaseException | None, _: Any) -> None:
        if isinstance(error, FilterError):
            raise FilterError(f"step {self.k}: {error}") from None


class ControlRows:
    """Where a control sits in a problem's ``U``: its rows by value, in a table built once
    (no comparison with every row at every step)."""

    def __init__(self, problem: PlanningProblem) -> None:
        self.problem = problem
        self._rows: dict[tuple[float, ...], int] = {}
        for row, control in enumerate(problem.controls.tolist()):
            self._rows.setdefault(tuple(control), row)
        self.where = "U" if problem.box is None else "U nor in its box [controls] lower/upper"
        """Where a control must lie, for an error message."""

    def row(self, control: Array) -> int | None:
        """The first row of ``U`` equal to ``control``, ``-1`` for a point of the box that is
        no row of ``U``, ``None`` for neither."""
        if control.shape != self.problem.controls.shape[1:]:
            return None
        row = self._rows.get(tuple(control.tolist()))
        if row is not None:
            return row
        return -1 if self.problem.in_box(control) else None

    def row_of(self, result: PlanResult, planner: str) -> int:
        """Row of ``U`` that a planner's ``result`` chose, ``-1`` for a control inside the
        problem's box that is no row of ``U`` (a continuous planner's); a
        :class:`ConfigurationError` naming ``planner`` for any other."""
        control = np.asarray(result.control)
        row = self.row(control)
        if row is None:
            raise ConfigurationError(
                f"planner {planner!r} returned control {control.tolist()}, which is not in the control "
                f"set {self.where}"
            )
        return row


class ClosedLoop:
    """The closed loop of one run, a step at a time: what :func:`simulate` drives with a
    planner, and what an agent outside (a Gymnasium environment) can drive control by control.

    Built from the scenario and the seed, it holds the truth, the run's noise (common
    random numbers: the same whatever the controls), the filter at ``k = 0`` and the
    run's observers, already shown the run and step 0. Each :meth:`step` applies one
    control: the truth moves, the sensor observes from the new true pose, the filter
    predicts and updates, the observers see step ``k + 1``. :meth:`finish` makes the
    :class:`Run`. A step that raises ends the run (the error names the step).

    Parameters
    ----------
    scenario
        Models, truth, landmarks, the control set ``U`` and the run length.
    steps
        The run length ``N`` (default: the scenario's ``[run] steps``).
    seed
        Fixes the run's noise.
    observers
        Watch the run besides the standard series (as :func:`simulate`'s).
    planner
        The planner that chooses the controls: the loop keeps a private copy, started for
        the run as :func:`simulate` starts it, at :attr:`planner` (``None``: the controls
        come from outside, and the run's ``planner`` is ``"none"``).
    record_measurements
        Keep every step's measurements and decisions (:attr:`Run.measurements`); by
        default (``None``) under an association other than ``known`` only, which the
        association counts are made from (``False`` is refused there).

    Raises
    ------
    ConfigurationError
        If ``planner`` is not a :class:`~activeslam.planning.Planner` or cannot plan the
        scenario (:class:`~activeslam.planning.ProblemCheckingPlanner`), ``steps`` or
        ``seed`` is not a valid integer, an observer is no
        :class:`~activeslam.observers.Observer`, ``record_measurements`` is no boolean
        (or ``False`` where it cannot be).
    FilterError
        If the filter at ``k = 0`` would be invalid.
    """

    def __init__(
        self,
        scenario: Scenario,
        *,
        steps: int | None = None,
        seed: int = 0,
        observers: Sequence[Observer] = (),
        planner: Planner | None = None,
        record_measurements: bool | None = None,
    ) -> None:
        if planner is not None:
            checked_planner(planner)
        horizon = scenario.steps if steps is None else steps
        if isinstance(horizon, bool) or not isinstance(horizon, int) or horizon < 1:
            raise ConfigurationError(f"steps must be a positive integer, got {horizon!r}")
        if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
            raise ConfigurationError(f"seed must be a non-negative integer, got {seed!r}")
        if record_measurements is not None and not isinstance(record_measurements, bool):
            raise ConfigurationError(
                f"record_measurements must be true, false or None, got {record_measurements!r}"
            )
        if record_measurements is False and not scenario.association.known:
            raise ConfigurationError(
                f"record_measurements=False: under association {scenario.association.method!r} every "
                "step's measurements are kept (the association counts are made from them)"
            )
        try:  # what every run of the scenario would fail with, before any work
            if planner is not None and isinstance(planner, ProblemCheckingPlanner):
                planner.check_problem(scenario.problem)
            check_map_growth(scenario, horizon)
        except ConfigurationError as exc:
            raise ConfigurationError(f"{scenario.source}: {exc}") from None
        self.scenario, self.problem, self.steps, self.seed = scenario, scenario.problem, horizon, seed
        self.records_measurements = (
            not scenario.association.known if record_measurements is None else record_measurements
        )
        """Whether the run keeps every step's measurements (:attr:`Run.measurements`)."""
        self._watching = (*(kind() for kind in STANDARD_SERIES), *checked_observers(observers))
        self.planner = None if planner is None else copy.deepcopy(planner)
        """The run's private copy of the planner, started for the run (``None``: none)."""
        self.planner_name = "none" if planner is None else getattr(planner, "name", type(planner).__name__)
        """The run's ``planner`` in its :class:`Run`."""
        if self.planner is not None:
            start_run(self.planner, self.problem, run_stream(seed, PLANNER_STREAM))
        self.rows = ControlRows(self.problem)
        """Where a control sits in ``U``."""
        self._noise = RunNoise(scenario, horizon, seed)
        self._truth = scenario.pose.copy()
        self._clutter = run_stream(seed, CLUTTER_STREAM)
        with AtStep(0):
            self._ekf, first = initial_filter(scenario, *self._received(), record=self.records_measurements)
        self._measurements = [] if first is None else [first]
        self._controls: list[Array] = []
        self._indices: list[int] = []
        self._seconds: list[float] = []
        self._nodes: list[int] = []
        self._distance = 0.0  # travelled along the true path, for the scenario's max_distance
        self._ended: str | None = None
        self.k = 0
        """The step the loop is at: the belief is ``P_k|k``."""
        started = RunStart(scenario, self.problem, self.planner, horizon, seed)
        for observer in self._watching:
            observer.start(started)
        self._record()

    @property
    def belief(self) -> Belief:
        """The filter's estimate at :attr:`k`."""
        return self._ekf.belief

    @property
    def true_pose(self) -> Array:
        """``(3,)`` the robot's true pose at :attr:`k` (read-only)."""
        pose = self._truth.view()
        pose.flags.writeable = False
        return pose

    @property
    def steps_left(self) -> int:
        """``N − k``: the decisions still to come."""
        return self.steps - self.k

    @property
    def done(self) -> bool:
        """Whether the run is over: ``N`` steps made, the scenario's ``max_distance``
        travelled, a step failed or the run finished."""
        return self._ended is not None or self.k >= self.steps

    def step(self, control: int | ArrayLike, *, seconds: float = 0.0, nodes: int = 0) -> Step:
        """Apply ``control`` and move the run to step ``k + 1``.

        Parameters
        ----------
        control
            A row index of ``U``, or a control (``(control_dim,)``): a row of ``U`` or, for
            a scenario with a box of controls, a point of the box.
        seconds
            The decision's time, recorded in :attr:`Run.planning_seconds`.
        nodes
            The decision's predicted filter steps, recorded in :attr:`Run.nodes`.

        Returns
        -------
        Step
            The run at the new step, as the observers saw it.

        Raises
        ------
        ControlError
            If ``control`` is no row index of ``U``, no row of ``U`` and not in its box, or
            the run is over; nothing was changed.
        FilterError
            If the filter step would leave an invalid estimate (the run ends).
        """
        if self.done:
            raise ControlError(f"the run is over at step {self.k} of {self.steps}; no control can be applied")
        index, u = self._chosen(control)
        scenario = self.scenario
        k = self.k
        try:
            # the truth and the estimate stepped in one call of the motion model (filled row by
            # row: np.stack costs more than the step's arithmetic on two poses)
            poses = np.empty((2, self._truth.shape[0]))
            poses[0], poses[1] = self._truth, self._ekf.belief.robot_mean
            noise = None
            if scenario.truth_noise:
                noise = np.zeros((2, scenario.motion.noise_dim))
                noise[0] = self._noise.process[k]
            previous, (self._truth, estimated) = self._truth, scenario.motion.step(poses, u, noise)
            with AtStep(k + 1):
                self._ekf.predict_checked(u, estimated)
                measured = filtered(
                    self._ekf,
                    k + 1,
                    *self._received(),
                    scenario.association,
                    scenario.num_landmarks,
                    self.records_measurements,
                )
        except BaseException as exc:
            self._ended = f"step {k + 1} failed: {exc}"
            raise
        if measured is not None:
            self._measurements.append(measured)
        self._controls.append(u)
        self._indices.append(index)
        self._seconds.append(float(seconds))
        self._nodes.append(int(nodes))
        self._distance += float(np.hypot(self._truth[0] - previous[0], self._truth[1] - previous[1]))
        self.k = k + 1
        if scenario.max_distance is not None and self._distance >= scenario.max_distance:
            self._ended = f"max_distance {scenario.max_distance:g} m travelled"
        return self._record()

    def finish(self) -> Run:
        """The record of the run so far (:meth:`record`); the run is over after."""
        self._ended = self._ended or "finished"
        return self.record()

    def record(self) -> Run:
        """The record of the run so far, its steps ``k = 0 … k`` (the run goes on)."""
        return Run(
            scenario=self.scenario.name,
            planner=self.planner_name,
            seed=self.seed,
            controls=np.array(self._controls).reshape(-1, self.problem.controls.shape[1]),
            control_indices=np.array(self._indices, dtype=int),
            planning_seconds=np.array(self._seconds),
            nodes=np.array(self._nodes, dtype=np.int64),
            landmarks=self.scenario.landmarks.copy(),
            final_belief=self._ekf.belief,
            series=MappingProxyType(collected(self._watching)),
            prior_std=self.scenario.prior_std,
            sample_time=sample_time_of(self.scenario.motion),
            association=self.scenario.association.method,
            measurements=tuple(self._measurements),
        )

    def _chosen(self, control: int | ArrayLike) -> tuple[int, Array]:
        """``(row of U or -1, control)`` of what :meth:`step` was given, or :class:`ControlError`."""
        controls = self.problem.controls
        if isinstance(control, int | np.integer) and not isinstance(control, bool):
            if not 0 <= control < controls.shape[0]:
                raise ControlError(f"control index must be in 0 … {controls.shape[0] - 1}, got {control}")
            return int(control), controls[control]
        try:
            u = np.array(control, dtype=float)
        except (TypeError, ValueError):
            raise ControlError(f"control must be a row index of U or a control, got {control!r}") from None
        row = self.rows.row(u)
        if row is None:
            raise ControlError(f"control {u.tolist()} is not in the control set {self.rows.where}")
        return row, u if row < 0 else controls[row]

    def _received(self) -> tuple[IntArray, Array]:
        """What the filter receives at the true pose (:func:`received`), with the sensor
        noise of the next step, none when the truth is exact (then none is drawn)."""
        noise = self._noise.sensor() if self.scenario.truth_noise else None
        return received(self.scenario, self._truth, noise, self._clutter)

    def _record(self) -> Step:
        """Show every observer the run at :attr:`k`."""
        step = Step(self.k, self.steps - self.k, self._ekf.belief, self._truth)
        for observer in self._watching:
            observer.observe(step)
        return step


def simulate(
    scenario: Scenario,
    planner: Planner,
    *,
    steps: int | None = None,
    seed: int = 0,
    progress: bool = False,
    observers: Sequence[Observer] = (),
    record_measurements: bool | None = None,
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
    record_measurements
        Keep every step's measurements and the filter's decisions in
        :attr:`Run.measurements` (by default only under an association other than ``known``).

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
    loop = ClosedLoop(
        scenario,
        steps=steps,
        seed=seed,
        observers=observers,
        planner=checked_planner(planner),
        record_measurements=record_measurements,
    )
    chooser, problem, name = loop.planner, loop.problem, loop.planner_name
    assert chooser is not None
    for _ in tqdm(
        range(loop.steps), desc=f"{scenario.name} · {name}", unit="step", disable=not progress, leave=False
    ):
        started = time.perf_counter()
        result = chooser.plan(loop.belief, loop.steps_left, problem)
        seconds = time.perf_counter() - started
        index = loop.rows.row_of(result, name)
        loop.step(index if index >= 0 else result.control, seconds=seconds, nodes=result.nodes)
        if loop.done:
            break
    return loop.finish()
