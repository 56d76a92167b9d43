"""``active``: ``explore`` that plans revisits to known landmarks when the robot has drifted.

Exploring, it decides as ``explore`` does (:class:`~activeslam_plugins.planners.Explore`:
``hybrid``'s search over the belief's landmarks plus virtual ones at the unseen nodes of a
grid, heading for the nearest unseen node where the search sees none), so it covers the
world as ``explore`` does. When the robot's position error ``√(P_xx + P_yy)`` exceeds a
threshold (``relocalise_ratio`` single-view errors, :func:`single_view_error`) and the steps
left can pay for it (``coverage_margin``, :meth:`Active.time_to_relocalise`), it
relocalises (active loop closing, Stachniss, Hähnel and Burgard 2004): at each re-plan it
builds *revisit* goals, the ``revisit_goals`` best-mapped landmarks (least position
variance), as many nearest ones, and the start of the run; for each a path of rows of ``U``
steered at it (:func:`~activeslam_plugins.routes.steer`, noise-free from the estimated
pose), all of one length, long enough for every goal to come into view
(:func:`steps_to_view`, at least ``path_length``, at most ``max_path_length``), so that the
rollout sees each loop closure it scores; and it scores every path in one batched rollout
of the look-ahead engine (:meth:`~activeslam.lookahead.LookaheadEngine.evaluate_controls`)
over the belief's landmarks plus virtual ones at the unseen nodes some path sees, by the
objective with the robot's pose variance charged once per landmark still expected
(:class:`RobotCharged`): every landmark yet to be mapped is initialised from the robot's
pose and inherits its error. Since every path is equally long, no normalisation by length
is needed. It follows the chosen path for ``replan_every`` steps (``K``), then re-plans (at
once, too, when the robot's position variance has grown ``replan_growth`` times since the
plan): towards the same goal, steered afresh from the new estimate, until that goal is in
view (``hold_goal``: the loop it chose is closed), then among all goals again. It
relocalises until the error has fallen to half the threshold, or to 1.5 times the
best-mapped landmark's (no revisit brings it lower), or has not fallen for as long as a
path takes; then it explores until a grid node it had not seen is in view before it
relocalises again (``cover_between``), so that it does not turn back short of the
frontier each time its error is back at the threshold.

Per-run state (the engine, the grid, the start, the plan, the mode) lives in one
:class:`ActiveRun`, made when the run starts (:func:`~activeslam.planning.start_run`,
:class:`~activeslam.planning.PerRunState`); the grid and the start are taken at its first
decision.
"""

from __future__ import annotations

import dataclasses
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

from .planners import WHOLE_CELLS, Explore, ExploreRun, VirtualGrid, virtual_prior_std
from .routes import steer

MAX_PATH_LENGTH = 10_000
"""Longest candidate path (steps)."""
RELOCALISED_FLOOR = 1.5
"""Relocalising ends once the robot's position error is at most this many times that of
the best-mapped landmark (no revisit brings it much lower)."""
MAX_GOALS = 1_000
"""Most revisit goals of one kind at a re-plan."""


@dataclass(eq=False)
class ActiveRun(ExploreRun):
    """What ``active`` keeps through one run: ``explore``'s (the engine, the virtual grid,
    the frontier target), where the run started, its length, the mode, and the revisit
    path being followed."""

    start: Array | None = None
    """``(2,)`` the estimated position at the first decision [m]."""
    first_steps_left: int = 0
    """``steps_left`` at the first decision: the run's length."""
    plan: tuple[int, ...] = ()
    """Rows of ``U`` of the chosen path still to apply."""
    applied: int = 0
    """Controls of the current plan applied so far."""
    planned_variance: float = math.inf
    """The robot's position variance (trace of its x, y block) when the plan was made."""
    goal: Array | None = None
    """The goal of the path being followed, which a re-plan holds until it is in view
    (``hold_goal``); ``None`` while exploring."""
    kind: str = "explore"
    """What the decision does: ``explore``, or go to a ``landmark`` or the ``start``."""
    relocalising: bool = False
    """Whether the robot is going back to known landmarks until its position uncertainty
    has fallen."""
    least_error: float = math.inf
    """The least position error of the robot while relocalising [m]."""
    stalled: int = 0
    """Decisions since relocalising last brought the robot's position error down."""
    resume_above: float = 0.0
    """The position error [m] above which relocalising starts again, besides the
    threshold: 1.5 times the least error reached by a relocalising that stalled."""
    unseen_when_stopped: int | None = None
    """Unseen grid nodes when relocalising last ended: with ``cover_between``, it starts
    again only once fewer are unseen (seen, or given up as out of reach by the frontier
    rule); ``None`` before the first."""
    travelled: float = 0.0
    """The distance [m] the controls chosen so far move the robot, noise-free: what is
    spent of the problem's travel budget (``max_distance``; counted only where there is one)."""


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


def steered_walk(
    problem: PlanningProblem, pose: Array, goal: Array, length: int
) -> tuple[tuple[int, ...], Array]:
    """``length`` rows of ``U``, each :func:`steer`'s choice towards ``goal`` from the
    noise-free prediction (:func:`~activeslam.lookahead.next_poses`) of the pose the
    previous ones reach from ``pose``, and the ``(length, 3)`` poses they reach."""
    indices, reached = [], []
    poses, own = np.asarray(pose, dtype=float)[None, :], np.zeros(1, dtype=np.intp)
    for _ in range(length):
        index = steer(problem, poses[0], goal)
        indices.append(index)
        poses = next_poses(problem.motion, poses, own, problem.controls[index : index + 1])
        reached.append(poses[0])
    return tuple(indices), np.reshape(np.asarray(reached, dtype=float), (length, -1))


def sees(problem: PlanningProblem, poses: Array, goal: Array) -> NDArray[np.bool_]:
    """``(...)`` whether the sensor sees the point ``goal`` ``(2,)`` from each of ``poses``
    ``(..., 3)``."""
    return np.asarray(problem.sensor.visible(poses, goal[None, :]), dtype=bool)[..., 0]


def steps_to_view(problem: PlanningProblem, poses: Array, goal: Array) -> int:
    """Steps along ``poses`` (``(L, 3)``, a :func:`steered_walk`'s) until the sensor sees
    ``goal`` (``L`` if it does not)."""
    seen = np.flatnonzero(sees(problem, poses, goal))
    return int(seen[0]) + 1 if seen.size else len(poses)


def step_lengths(problem: PlanningProblem, pose: Array, controls: Array) -> Array:
    """``(c,)`` the distance [m] one step of each of ``controls`` ``(c, control_dim)`` moves
    the robot from ``pose``, noise-free (:func:`~activeslam.lookahead.next_poses`)."""
    pose = np.asarray(pose, dtype=float)
    controls = np.atleast_2d(np.asarray(controls, dtype=float))
    moved = next_poses(problem.motion, pose[None, :], np.zeros(len(controls), dtype=np.intp), controls)
    return np.asarray(np.hypot(*(moved[:, :2] - pose[:2]).T), dtype=float)


def budgeted_steps(problem: PlanningProblem, steps_left: int, travelled: float, pose: Array) -> int:
    """``steps_left``, or fewer where the problem's travel budget (``max_distance``) ends
    the run first: the budget left over the longest step a row of ``U`` makes from
    ``pose`` (at least 1; a run ends at the first step that reaches the budget)."""
    if problem.max_distance is None:
        return steps_left
    longest = float(step_lengths(problem, pose, problem.controls).max())
    if longest <= 0.0:
        return steps_left
    return max(1, min(steps_left, math.ceil((problem.max_distance - travelled) / longest)))


class Active(Explore):
    """``explore`` that plans revisits to known landmarks when the robot has drifted.

    See the module docstring for the method; the options of ``explore`` (``horizon``,
    ``virtual``, ``spacing``, ``prior_std``, ``frontier``, ``max_virtual``) shape its
    exploring decisions.

    Parameters
    ----------
    path_length : int
        Least steps of every revisit path (the common horizon at which they are scored).
    max_path_length : int
        Most steps of a revisit path lengthened to bring its goal into view.
    replan_every : int
        ``K``: steps of the chosen path applied before re-planning.
    replan_growth : float, optional
        Re-plan before ``K`` steps when the robot's position variance exceeds this factor
        (at least 1) times its value at the plan; default never.
    revisit_goals : int
        Best-mapped landmarks, and as many nearest ones, taken as goals (the start of the
        run is one more).
    robot_charge : bool
        Also charge the robot's pose variance at the end of each path once per landmark
        expected in the unseen ground (:class:`RobotCharged`, :func:`expected_landmarks`).
    lever : float, optional
        The distance [m] at which the heading's variance is charged (``lever²`` times);
        default half the sensor's ``max_range``.
    relocalise_ratio : float
        The robot starts relocalising when its position error exceeds this many times
        :func:`single_view_error` at ``lever``; it stops at half that, or at
        :data:`RELOCALISED_FLOOR` times the best-mapped landmark's error.
    relocalise_above : float, optional
        That threshold [m] given directly instead.
    hold_goal : bool
        While relocalising, re-plan towards the goal chosen until it is in view from the
        estimated pose, rather than among all goals at every re-plan.
    cover_between : bool
        After relocalising, explore until a grid node not seen before comes into view
        before relocalising again.
    coverage_margin : float
        Relocalise only while the steps left exceed this many times those that covering
        the unseen grid nodes is expected to take.
    """

    name = "active"

    whole_cells = WHOLE_CELLS
    path_length = Option(
        "integer",
        20,
        "Least steps of every revisit path (the common horizon at which they are scored).",
        minimum=1,
        maximum=MAX_PATH_LENGTH,
    )
    max_path_length = Option(
        "integer",
        100,
        "Most steps of a revisit path lengthened to bring its goal into view.",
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
        "Relocalise above this many single-view errors of robot position error.",
        positive=True,
    )
    relocalise_above = Option(
        "number", None, "That threshold [m] given directly; unset: from relocalise_ratio.", positive=True
    )
    hold_goal = Option(
        "boolean",
        True,
        "While relocalising, re-plan towards the goal chosen until it is in view, instead of choosing anew.",
    )
    cover_between = Option(
        "boolean",
        True,
        "After relocalising, explore until a grid node unseen when it ended is seen (or given up) "
        "before relocalising again; false: relocalise whenever the error is above the threshold.",
    )
    coverage_margin = Option(
        "number",
        2.0,
        "Relocalise only while the steps left exceed this many times those expected to cover the rest.",
        minimum=0.0,
    )

    def __post_init__(self) -> None:
        if self.replan_every > self.path_length:
            raise ConfigurationError(
                f"replan_every must be at most path_length ({self.path_length}), got {self.replan_every!r}"
            )
        if self.path_length > self.max_path_length:
            raise ConfigurationError(
                f"max_path_length must be at least path_length ({self.path_length}), "
                f"got {self.max_path_length!r}"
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

    def time_to_relocalise(self, run: ActiveRun, steps_left: int) -> bool:
        """Whether the steps left exceed ``coverage_margin`` times those that covering the
        unseen grid nodes is expected to take, at the rate nodes were covered so far (always,
        once every node is seen)."""
        assert run.grid is not None  # laid by begun_run
        unseen = self.unseen_nodes(run)
        if not unseen:
            return True
        taken = run.first_steps_left - steps_left
        covered = run.grid.unseen.size - unseen
        if not covered or not taken:
            return False
        return steps_left > self.coverage_margin * unseen * taken / covered

    def update_mode(self, belief: Belief, problem: PlanningProblem, run: ActiveRun, steps_left: int) -> bool:
        """Start relocalising when the robot's position error (``√(P_xx + P_yy)``) is above
        the threshold and there is time (:meth:`time_to_relocalise`); stop when there is no
        time, when the error is below half the threshold or no more than 1.5 times that of
        the best-mapped landmark (the most a revisit can bring it down to), or when as many
        decisions as the path being followed is long (at least ``replan_every``) have
        passed without bringing it lower (then it starts again only above 1.5 times the
        least error reached, too). With ``cover_between`` it starts again only once the
        exploring since it last stopped has seen a grid node not seen before, with the
        exceptions of :meth:`explored_since`. Whether the mode changed."""
        if not self.time_to_relocalise(run, steps_left):
            if not run.relocalising:
                return False
            self.stop_relocalising(run, run.resume_above)
            return True
        sigma = math.sqrt(position_variance(belief))
        threshold = self.relocalise_threshold(problem)
        if not run.relocalising:
            if sigma > max(threshold, run.resume_above) and self.explored_since(run):
                run.relocalising, run.least_error, run.stalled = True, sigma, 0
                return True
            return False
        if sigma < run.least_error:
            run.least_error, run.stalled = sigma, 0
        else:
            run.stalled += 1
        variances = np.diag(belief.cov)[ROBOT_DIM:].reshape(-1, 2).sum(axis=1)
        floor = RELOCALISED_FLOOR * math.sqrt(float(variances.min())) if variances.size else math.inf
        stalled = run.stalled > max(self.replan_every, len(run.plan))
        if sigma <= max(0.5 * threshold, floor) or stalled:
            self.stop_relocalising(run, RELOCALISED_FLOOR * run.least_error if stalled else 0.0)
            return True
        return False

    def stop_relocalising(self, run: ActiveRun, resume_above: float) -> None:
        """End relocalising, whatever ended it: it starts again only above ``resume_above``
        besides the threshold, and (``cover_between``) once exploring has seen a node not
        seen now."""
        run.relocalising, run.resume_above = False, resume_above
        run.unseen_when_stopped = self.unseen_nodes(run)

    @staticmethod
    def unseen_nodes(run: ActiveRun) -> int:
        """The grid nodes not yet seen."""
        assert run.grid is not None  # laid by begun_run
        return int(run.grid.unseen.sum())

    def explored_since(self, run: ActiveRun) -> bool:
        """Whether relocalising may start again: always without ``cover_between``, before
        the first relocalising, or once every node is seen; else once a node unseen when
        relocalising last ended has been seen since (or given up as out of reach by the
        frontier rule, so that nodes it cannot reach do not hold it for ever). Relocalising
        again before that turns the robot back before it reaches new ground, so that it goes
        to and fro without covering any."""
        if not self.cover_between or run.unseen_when_stopped is None:
            return True
        unseen = self.unseen_nodes(run)
        return unseen == 0 or unseen < run.unseen_when_stopped

    def new_run(self, problem: PlanningProblem) -> ActiveRun:
        """The run's engine; no grid, start or plan yet (laid at the first decision)."""
        return ActiveRun(problem, self.engine_for(problem))

    def run_for(self, problem: PlanningProblem) -> ActiveRun:
        """The state of the run on ``problem`` (:class:`~activeslam.planning.PerRunState`)."""
        run: ActiveRun = self._state(problem)
        return run

    def begun_run(
        self, belief: Belief, steps_left: int, problem: PlanningProblem
    ) -> tuple[ActiveRun, VirtualGrid]:
        """The state of the run on ``problem`` and its virtual grid: at the run's first
        decision the grid is laid over the problem's bounds (as ``explore`` lays it), and
        the start and the run's length taken."""
        run = self.run_for(problem)
        if run.grid is None:
            run.grid = VirtualGrid.over(problem, belief, self.spacing, whole_cells=self.whole_cells)
            run.start = belief.robot_mean[:2].copy()
            run.first_steps_left = steps_left
        return run, run.grid

    def goals(self, belief: Belief, run: ActiveRun) -> tuple[Array, list[str]]:
        """``(g, 2)`` the revisit goals (:func:`revisit_goals`, then the start) and their
        kinds (``landmark``, ``start``)."""
        assert run.start is not None  # taken by begun_run
        revisit = revisit_goals(belief, self.revisit_goals)
        return np.vstack([revisit, run.start[None]]), ["landmark"] * len(revisit) + ["start"]

    def held_goal(self, problem: PlanningProblem, belief: Belief, run: ActiveRun) -> Array | None:
        """The goal of the path being followed, if a re-plan keeps it (``hold_goal``): while
        it is not yet in view from the estimated pose; else ``None``.

        Holding commits the robot to the loop closure it chose. Choosing anew at every
        re-plan lets it turn from one goal to the next as each looks better from where it
        has got to, so that it wanders, with one landmark or none in view, while its error
        grows.
        """
        if self.hold_goal and run.goal is not None and not sees(problem, belief.robot_mean, run.goal):
            return run.goal
        return None

    def revisit_paths(
        self, problem: PlanningProblem, belief: Belief, goals: Array, steps_left: int
    ) -> NDArray[np.int64]:
        """``(g, L)`` a path steered at each goal (:func:`steered_walk`), all of one length
        ``L``: ``path_length``, or more (up to ``max_path_length``) where a goal takes longer
        to bring into view (:func:`steps_to_view`), so that the rollout sees each loop
        closure it scores; at most ``steps_left``. Each walk is made once, at the longest
        length, and cut."""
        walks = [steered_walk(problem, belief.robot_mean, goal, self.max_path_length) for goal in goals]
        reach = max(
            steps_to_view(problem, poses, goal) for (_, poses), goal in zip(walks, goals, strict=True)
        )
        length = min(max(self.path_length, reach), steps_left)
        return np.array([indices[:length] for indices, _ in walks], dtype=np.int64)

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
        """``explore``'s decision while exploring; while relocalising, the next control of
        the revisit path being followed, re-planning every ``replan_every`` steps (or on a
        rise of the robot's uncertainty; towards the same goal while :meth:`held_goal`
        returns it). Where the problem has a travel budget, the steps left are those it
        leaves (:func:`budgeted_steps`), so that relocalising and coverage are paced to the
        run's real end. ``details`` says whether the robot is ``relocalising``, the
        decision's ``kind`` and, while relocalising, whether it re-planned, the goal, and
        then whether the goal was ``held``, the goals' kinds and the chosen path's scored
        objective (``objective_with_virtual``); ``objective`` is that of the chosen path on
        the belief's own landmarks (the engine's rollout), ``None`` when following."""
        started = time.perf_counter()
        steps_left = integer("steps_left", steps_left, minimum=1)
        run = self.run_for(problem)
        result = self.decide(
            belief, budgeted_steps(problem, steps_left, run.travelled, belief.robot_mean), problem, started
        )
        if problem.max_distance is not None:
            run.travelled += float(step_lengths(problem, belief.robot_mean, result.control)[0])
        return result

    def decide(self, belief: Belief, steps_left: int, problem: PlanningProblem, started: float) -> PlanResult:
        """:meth:`plan`'s decision with ``steps_left`` those the budget leaves; ``started``
        the time the decision began (:func:`time.perf_counter`)."""
        run, grid = self.begun_run(belief, steps_left, problem)
        grid.mark_seen(belief.robot_mean, problem.sensor)
        grown = position_variance(belief) > self.growth_limit * run.planned_variance
        switched = self.update_mode(belief, problem, run, steps_left)
        if not run.relocalising:
            run.plan, run.kind, run.goal = (), "explore", None
            explored = super().plan(belief, steps_left, problem)
            return dataclasses.replace(
                explored, details={**explored.details, "relocalising": False, "kind": "explore"}
            )
        if run.applied < min(self.replan_every, len(run.plan)) and not grown and not switched:
            assert run.goal is not None  # set with the plan
            run.applied += 1
            return PlanResult.from_indices(
                problem,
                run.plan[run.applied - 1 :],
                objective=None,
                nodes=0,
                seconds=time.perf_counter() - started,
                details={
                    "relocalising": True,
                    "replanned": False,
                    "goal": run.goal.tolist(),
                    "kind": run.kind,
                },
            )
        held = self.held_goal(problem, belief, run)
        goals, kinds = self.goals(belief, run) if held is None else (held[None], [run.kind])
        paths = self.revisit_paths(problem, belief, goals, steps_left)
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
                "relocalising": True,
                "replanned": True,
                "held": held is not None,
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
            "explore, and when the robot has drifted, paths back to known landmarks scored in one "
            "batched rollout, followed K steps at a time, each revisit after new ground is seen "
            "(options relocalise_ratio, revisit_goals, path_length, replan_every, hold_goal, "
            "cover_between, coverage_margin)",
            PlannerCapabilities(looks_ahead=True, stochastic=False, uses_objective=True),
        )
    ]
