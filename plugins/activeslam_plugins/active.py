"""``active``: exploration that plans revisits, scoring whole candidate paths at once.

At each re-plan the planner builds candidate goals of two kinds:

- *frontier* goals: unseen nodes of the virtual grid (the grid ``explore`` lays,
  :class:`~activeslam_plugins.planners.VirtualGrid`), the nearest in each of
  ``frontier_goals`` sectors around the robot, so that they point different ways;
- *revisit* goals: the ``revisit_goals`` best-mapped landmarks of the belief (least
  position variance) and the start of the run, places whose re-observation pulls the
  robot's uncertainty back down (active loop closing, Stachniss, Hähnel and Burgard 2004).

For each goal it steers (:func:`~activeslam_plugins.routes.steer`, noise-free from the
estimated pose) for ``path_length`` steps, so every candidate is a path of rows of ``U``
of the same length; once a goal is reached the path keeps steering at it, circling it.
All candidates are scored in one batched rollout of the look-ahead engine
(:meth:`~activeslam.lookahead.LookaheadEngine.evaluate_controls`) over the belief's
landmarks plus virtual ones at the unseen grid nodes some candidate sees (as ``explore``:
each with ``prior_std² I``), by the planner's objective (default trace) at that common
horizon: since every path is equally long, no normalisation by length is needed, and a
path that maps new ground from a drifted pose gains less than one that first relocalises,
because the virtual landmarks it maps inherit the robot's uncertainty.

The chosen path is followed for ``replan_every`` steps (``K``), then the planner re-plans;
it also re-plans at once when the robot's position variance has grown by ``replan_growth``
times since the plan was made. Per-run state (the engine, the grid, the start, the plan)
lives in one :class:`ActiveRun`, made when the run starts
(:func:`~activeslam.planning.start_run`, :class:`~activeslam.planning.PerRunState`); the
grid and the start are taken at its first decision. Its engines are of the planner's
``engine_class``, as every look-ahead planner's
(:class:`~activeslam_plugins.planners.EnginePlanner`).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from activeslam import hookimpl
from activeslam.belief import Belief
from activeslam.errors import ConfigurationError
from activeslam.geometry import range_or_nominal, with_virtual_landmarks
from activeslam.lookahead import LookaheadEngine, next_poses
from activeslam.models import ROBOT_DIM, Array
from activeslam.options import Option, integer
from activeslam.planning import Objective, PlanningProblem, PlanResult
from activeslam.specs import PlannerCapabilities, PlannerSpec

from .planners import (
    GRID_SPACING,
    VIRTUAL_PRIOR_STD,
    EnginePlanner,
    LookaheadRun,
    VirtualGrid,
    virtual_prior_std,
)
from .routes import steer

MAX_PATH_LENGTH = 10_000
"""Longest candidate path (steps)."""
RELOCALISED_FLOOR = 1.5
"""Relocalising ends once the robot's position error is at most this many times that of
the best-mapped landmark (no revisit brings it much lower)."""
MAX_GOALS = 1_000
"""Most goals of one kind at a re-plan."""


@dataclass(eq=False)
class ActiveRun(LookaheadRun):
    """What ``active`` keeps through one run: the run's engine, the virtual grid, where the
    run started, and the plan being followed."""

    grid: VirtualGrid | None = None
    """The virtual grid over the world's bounds, laid at the first decision."""
    start: Array | None = None
    """``(2,)`` the estimated position at the first decision [m]."""
    plan: tuple[int, ...] = ()
    """Rows of ``U`` of the chosen path still to apply."""
    applied: int = 0
    """Controls of the current plan applied so far."""
    planned_variance: float = math.inf
    """The robot's position variance (trace of its x, y block) when the plan was made."""
    goal: Array | None = None
    """The goal of the path being followed (the start, before the first plan)."""
    kind: str = "start"
    """The goal's kind (``frontier``, ``landmark``, ``start``)."""
    relocalising: bool = False
    """Whether the robot is going back to known landmarks (only revisit goals) until its
    position uncertainty has fallen."""
    least_error: float = math.inf
    """The least position error of the robot while relocalising [m]."""
    stalled: int = 0
    """Decisions since relocalising last brought the robot's position error down."""
    resume_above: float = 0.0
    """The position error [m] above which relocalising starts again, besides the
    threshold: 1.5 times the least error reached by a relocalising that stalled."""


class RobotCharged:
    """``objective(P) + charge · (P_xx + P_yy + lever² P_φφ)``: an objective that also charges
    the robot's pose uncertainty, ``charge`` times.

    Every landmark still to be mapped will be initialised from the robot's pose, so its
    error will be at least the robot's then: its position error, plus its heading error
    times the distance at which the landmark is seen (``lever``). A path that leaves the
    robot uncertain costs the map that much once per landmark yet to come; ``charge`` is
    that count, expected. Diagonal weights where the objective has them (the engine's fast
    leaves).
    """

    def __init__(self, objective: Objective, charge: float, lever: float) -> None:
        self.objective = objective
        self.robot_weights = charge * np.array([1.0, 1.0, lever**2])
        self.name = f"{objective.name}+robot"

    def __call__(self, covs: Array) -> Array:
        """Costs of ``covs`` ``(..., n, n)``."""
        covs = np.asarray(covs, dtype=float)
        robot = np.diagonal(covs, axis1=-2, axis2=-1)[..., :ROBOT_DIM] @ self.robot_weights
        return np.asarray(self.objective(covs), dtype=float) + robot

    def diagonal_weights(self, num_states: int) -> Array | None:
        """The objective's weights plus the robot's, or ``None`` where it has none."""
        weights_of = getattr(self.objective, "diagonal_weights", None)
        weights = None if weights_of is None else weights_of(num_states)
        if weights is None:
            return None
        weights = np.array(weights, dtype=float)
        weights[:ROBOT_DIM] += self.robot_weights
        return weights


def expected_landmarks(belief: Belief, grid: VirtualGrid) -> float:
    """Landmarks expected in the unseen part of the grid: the unseen nodes times the
    landmarks mapped per node seen so far."""
    unseen = int(grid.unseen.sum())
    seen = grid.unseen.size - unseen
    return unseen * len(belief.landmark_ids) / max(seen, 1)


def single_view_error(sensor: Any, distance: float) -> float:
    """``√(σ_r² + (distance · σ_b)²)`` [m]: the position error of a landmark seen once at
    ``distance`` by a range-bearing sensor (``noise_std = [σ_r, σ_b]``); for another
    sensor, the square root of its largest noise variance."""
    std = getattr(sensor, "noise_std", None)
    if std is not None and len(std) == 2:
        return math.hypot(float(std[0]), distance * float(std[1]))
    return math.sqrt(float(np.linalg.eigvalsh(sensor.noise_cov)[-1]))


def position_variance(belief: Belief) -> float:
    """Trace of the robot's x, y covariance block [m²]."""
    return float(np.trace(belief.cov[:2, :2]))


def frontier_goals(points: Array, position: Array, sectors: int) -> Array:
    """``(≤ sectors, 2)`` the nearest of ``points`` to ``position`` in each of ``sectors``
    equal angular sectors around it (empty sectors give none), nearest first."""
    if points.shape[0] == 0:
        return points
    offsets = points - position
    distances = np.hypot(*offsets.T)
    sector = np.floor((np.arctan2(offsets[:, 1], offsets[:, 0]) + math.pi) / (2 * math.pi) * sectors)
    sector = np.minimum(sector.astype(int), sectors - 1)
    chosen = [
        int(members[np.argmin(distances[members])])
        for s in range(sectors)
        if (members := np.flatnonzero(sector == s)).size
    ]
    chosen.sort(key=lambda i: float(distances[i]))
    return points[chosen]


def revisit_goals(belief: Belief, count: int) -> Array:
    """``(≤ 2·count, 2)`` the estimated positions of the ``count`` landmarks of least
    position variance (trace of their 2 × 2 block), best first, then of the ``count``
    nearest the robot not among them, nearest first; ties to the lower slot."""
    if not belief.landmark_ids or not count:
        return np.empty((0, 2))
    means = belief.landmark_means
    variances = np.diag(belief.cov)[ROBOT_DIM:].reshape(-1, 2).sum(axis=1)
    best = list(np.argsort(variances, kind="stable")[:count])
    distances = np.hypot(*(means - belief.robot_mean[:2]).T)
    nearest = [i for i in np.argsort(distances, kind="stable") if i not in best][:count]
    return np.asarray(means[best + nearest])


def steered_path(problem: PlanningProblem, pose: Array, goal: Array, length: int) -> tuple[int, ...]:
    """``length`` rows of ``U``, each :func:`steer`'s choice towards ``goal`` from the
    noise-free prediction (:func:`~activeslam.lookahead.next_poses`) of the pose the
    previous ones reach from ``pose``."""
    indices, poses, own = [], np.asarray(pose, dtype=float)[None, :], np.zeros(1, dtype=np.intp)
    for _ in range(length):
        index = steer(problem, poses[0], goal)
        indices.append(index)
        poses = next_poses(problem.motion, poses, own, problem.controls[index : index + 1])
    return tuple(indices)


class Active(EnginePlanner):
    """Plans paths to new ground and back to known landmarks, scored by one batched rollout.

    See the module docstring for the method.

    Parameters
    ----------
    path_length : int
        Steps of every candidate path (the common horizon at which they are scored).
    replan_every : int
        ``K``: steps of the chosen path applied before re-planning.
    replan_growth : float, optional
        Re-plan before ``K`` steps when the robot's position variance exceeds this factor
        (at least 1) times its value at the plan; default never.
    frontier_goals : int
        Sectors around the robot, each giving its nearest unseen grid node as a goal.
    revisit_goals : int
        Best-mapped landmarks taken as goals (the start of the run is one more).
    robot_charge : bool
        Also charge the robot's position variance at the end of each path once per
        landmark expected in the unseen ground (:class:`RobotCharged`, :func:`expected_landmarks`).
    lever : float, optional
        The distance [m] at which the heading's variance is charged (``lever²`` times);
        default half the sensor's ``max_range``.
    relocalise_ratio : float
        The robot starts relocalising (only revisit goals) when its position error exceeds
        this many times :func:`single_view_error` at ``lever``; it stops at half that, or
        at :data:`RELOCALISED_FLOOR` times the best-mapped landmark's error.
    relocalise_above : float, optional
        That threshold [m] given directly instead.
    spacing : float, optional
        The virtual grid's largest spacing [m]; default half the sensor's ``max_range``.
    prior_std : float, optional
        Standard deviation [m] per coordinate of a virtual landmark; default the problem's.
    objective : Objective
        What the rollout minimises at the end of each path (default trace(P)).
    max_memory_mb, max_nodes
        The look-ahead engine's bounds.
    """

    name = "active"

    path_length = Option(
        "integer",
        20,
        "Steps of every candidate path (the common horizon at which they are scored).",
        minimum=1,
        maximum=MAX_PATH_LENGTH,
    )
    replan_every = Option(
        "integer",
        5,
        "K: steps of the chosen path applied before re-planning (≤ path_length).",
        minimum=1,
    )
    replan_growth = Option(
        "number",
        None,
        "Re-plan before K steps once the robot's position variance is this many times its value at the plan; "
        "unset: never.",
        minimum=1.0,
    )
    frontier_goals = Option(
        "integer",
        8,
        "Sectors around the robot, each giving its nearest unseen grid node as a goal.",
        minimum=0,
        maximum=MAX_GOALS,
    )
    revisit_goals = Option(
        "integer",
        3,
        "Best-mapped landmarks, and as many nearest ones, taken as goals (the start is one more).",
        minimum=0,
        maximum=MAX_GOALS,
    )
    robot_charge = Option(
        "boolean",
        True,
        "Charge the robot's pose variance once per landmark expected in the unseen ground.",
    )
    lever = Option(
        "number",
        None,
        "The distance [m] at which the heading's variance is charged; unset: half the sensor's range.",
        minimum=0.0,
    )
    relocalise_ratio = Option(
        "number",
        5.0,
        "Relocalise (revisit goals only) above this many single-view errors of robot position error.",
        positive=True,
    )
    relocalise_above = Option(
        "number", None, "That threshold [m] given directly; unset: from relocalise_ratio.", positive=True
    )
    spacing = GRID_SPACING
    prior_std = VIRTUAL_PRIOR_STD
    objective = Option("objective", doc="What the rollout minimises at the end of each path.")

    def __post_init__(self) -> None:
        if self.replan_every > self.path_length:
            raise ConfigurationError(
                f"replan_every must be at most path_length ({self.path_length}), got {self.replan_every!r}"
            )

    @property
    def growth_limit(self) -> float:
        """``replan_growth``, or ``inf`` when unset."""
        return math.inf if self.replan_growth is None else self.replan_growth

    def lever_for(self, problem: PlanningProblem) -> float:
        """The distance [m] at which a heading error is charged: ``lever``, else half the
        sensor's range (:func:`~activeslam.geometry.range_or_nominal`; the mean distance of
        a point of the disc it sees is 2/3 of it)."""
        if self.lever is not None:
            return self.lever
        return 0.5 * range_or_nominal(problem.sensor)

    def relocalise_threshold(self, problem: PlanningProblem) -> float:
        """``relocalise_above`` [m], else ``relocalise_ratio`` times the position error of
        a landmark seen once from an exact pose at half the sensor's range
        (:func:`single_view_error`)."""
        if self.relocalise_above is not None:
            return self.relocalise_above
        return self.relocalise_ratio * single_view_error(problem.sensor, self.lever_for(problem))

    def update_mode(self, belief: Belief, problem: PlanningProblem, run: ActiveRun) -> bool:
        """Start relocalising when the robot's position error (``√(P_xx + P_yy)``) is above
        the threshold, stop when it is below half of it, no more than 1.5 times that of
        the best-mapped landmark (the most a revisit can bring it down to), or when
        ``replan_every`` decisions have passed without bringing it lower (then it starts
        again only above 1.5 times the least error reached, too); whether the mode changed."""
        sigma = math.sqrt(position_variance(belief))
        threshold = self.relocalise_threshold(problem)
        if not run.relocalising and sigma > max(threshold, run.resume_above):
            run.relocalising, run.least_error, run.stalled = True, sigma, 0
            return True
        if run.relocalising:
            if sigma < run.least_error:
                run.least_error, run.stalled = sigma, 0
            else:
                run.stalled += 1
            variances = np.diag(belief.cov)[ROBOT_DIM:].reshape(-1, 2).sum(axis=1)
            floor = RELOCALISED_FLOOR * math.sqrt(float(variances.min())) if variances.size else math.inf
            if sigma <= max(0.5 * threshold, floor) or run.stalled > self.replan_every:
                stalled = run.stalled > self.replan_every
                run.relocalising = False
                run.resume_above = RELOCALISED_FLOOR * run.least_error if stalled else 0.0
                return True
        return False

    def new_run(self, problem: PlanningProblem) -> ActiveRun:
        """The run's engine; no grid, start or plan yet (laid at the first decision)."""
        return ActiveRun(problem, self.engine_for(problem))

    def run_for(self, problem: PlanningProblem) -> ActiveRun:
        """The state of the run on ``problem`` (:class:`~activeslam.planning.PerRunState`)."""
        run: ActiveRun = self._state(problem)
        return run

    def begun_run(self, belief: Belief, problem: PlanningProblem) -> tuple[ActiveRun, VirtualGrid]:
        """The state of the run on ``problem`` and its virtual grid: at the run's first
        decision the grid is laid over the problem's bounds and the start taken, from
        ``belief``."""
        run = self.run_for(problem)
        if run.grid is None:
            run.grid = VirtualGrid.over(problem, belief, self.spacing)
            run.start = run.goal = belief.robot_mean[:2].copy()
        return run, run.grid

    def goals(self, belief: Belief, unseen: Array, run: ActiveRun) -> tuple[Array, list[str]]:
        """``(g, 2)`` the candidate goals and their kinds (``frontier``, ``landmark``, ``start``)."""
        position = belief.robot_mean[:2]
        frontier = (
            frontier_goals(unseen, position, self.frontier_goals)
            if self.frontier_goals and not run.relocalising
            else unseen[:0]
        )
        revisit = revisit_goals(belief, self.revisit_goals)
        assert run.start is not None  # taken by begun_run
        goals = np.vstack([frontier, revisit, run.start[None]])
        kinds = ["frontier"] * len(frontier) + ["landmark"] * len(revisit) + ["start"]
        return goals, kinds

    def score(
        self, belief: Belief, run: ActiveRun, grid: VirtualGrid, paths: NDArray[np.int64]
    ) -> tuple[Array, int]:
        """The objective at the end of each path ``(B, L)`` of rows of ``U``, in one batched
        rollout over the belief's landmarks plus virtual ones at the unseen grid nodes some
        path sees (with the robot charged, ``robot_charge``, by an engine of the planner's
        :attr:`engine_class`); and the virtual landmarks used."""
        problem = run.problem
        engine = run.engine
        if self.robot_charge:
            charged = RobotCharged(self.objective, expected_landmarks(belief, grid), self.lever_for(problem))
            engine = self.engine_for(problem, charged)
        unseen = grid.points[grid.unseen]
        controls = problem.controls[paths]
        seen = np.zeros(unseen.shape[0], dtype=bool)
        if unseen.shape[0]:
            poses = run.engine.walk(belief.robot_mean, controls)
            seen = run.engine.visible(poses.reshape(-1, poses.shape[-1]), unseen, from_any=True)
        virtual = with_virtual_landmarks(belief, unseen[seen], virtual_prior_std(problem, self.prior_std))
        return engine.evaluate_controls(virtual, controls), int(seen.sum())

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """The next control of the path being followed, re-planning every ``replan_every``
        steps (or on a rise of the robot's uncertainty); ``details`` says whether this
        decision re-planned, and then the goals' kinds, the chosen one and its scored
        objective (``objective_with_virtual``). ``objective`` is that of the chosen path on
        the belief's own landmarks (the engine's rollout), ``None`` when following."""
        started = time.perf_counter()
        steps_left = integer("steps_left", steps_left, minimum=1)
        run, grid = self.begun_run(belief, problem)
        unseen = grid.mark_seen(belief.robot_mean, problem.sensor)
        grown = position_variance(belief) > self.growth_limit * run.planned_variance
        switched = self.update_mode(belief, problem, run)
        if run.plan and run.applied < self.replan_every and not grown and not switched:
            assert run.goal is not None  # the start, or a plan's goal
            run.applied += 1
            return PlanResult.from_indices(
                problem,
                run.plan[run.applied - 1 :],
                objective=None,
                nodes=0,
                seconds=time.perf_counter() - started,
                details={
                    "replanned": False,
                    "goal": run.goal.tolist(),
                    "kind": run.kind,
                    "relocalising": run.relocalising,
                },
            )
        goals, kinds = self.goals(belief, unseen, run)
        length = min(self.path_length, steps_left)
        paths = np.array(
            [steered_path(problem, belief.robot_mean, goal, length) for goal in goals], dtype=np.int64
        )
        values, virtual = self.score(belief, run, grid, paths)
        best = LookaheadEngine.least(values)
        run.plan, run.applied = tuple(int(i) for i in paths[best]), 1
        run.planned_variance = position_variance(belief)
        run.goal, run.kind = goals[best], kinds[best]
        return PlanResult.from_indices(
            problem,
            run.plan,
            objective=run.engine.evaluate(belief, run.plan),
            nodes=int(paths.size),
            seconds=time.perf_counter() - started,
            details={
                "replanned": True,
                "relocalising": run.relocalising,
                "goal": run.goal.tolist(),
                "kind": run.kind,
                "kinds": kinds,
                "virtual_landmarks": virtual,
                "objective_with_virtual": float(values[best]),
            },
        )


@hookimpl
def activeslam_register_planners() -> list[PlannerSpec]:
    """The planner that plans revisits."""
    return [
        PlannerSpec(
            "active",
            Active,
            "candidate paths to frontier nodes and back to known landmarks, scored in one batched "
            "rollout over real plus virtual landmarks; follows the best for K steps (options "
            "path_length, replan_every, frontier_goals, revisit_goals)",
            PlannerCapabilities(looks_ahead=True, stochastic=False, uses_objective=True),
        )
    ]
