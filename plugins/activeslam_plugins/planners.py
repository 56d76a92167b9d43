"""Built-in planners: the circular baseline and the paper's look-ahead planners.

The look-ahead planners differ only in the horizon they search at each decision:

====================  ===============================================  ==========
planner               horizon searched with ``s`` steps left            paper
====================  ===============================================  ==========
``greedy``            1                                                eq. (13)
``nstep``             ``s`` once at the start, then open loop          eq. (16)
``mpc``               ``s`` (shrinking), first control applied          eq. (17)
``hybrid``            ``N0`` while ``s > N0``, then ``s``                §V.D
``receding``          ``N0`` at every step                              §V.B
``continuous``        as ``hybrid``, then refined inside a box of controls
``explore``           as ``hybrid``, over real plus virtual landmarks
====================  ===============================================  ==========
"""

from __future__ import annotations

import math
import time
import warnings
from abc import abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from activeslam import hookimpl
from activeslam.belief import Belief
from activeslam.errors import ActiveSlamWarning, ConfigurationError
from activeslam.geometry import (
    NOMINAL_RANGE,
    bounds_of,
    grid_points,
    range_or_nominal,
    with_virtual_landmarks,
)
from activeslam.lookahead import MAX_MEMORY_MB, MAX_NODES, LookaheadEngine
from activeslam.lookahead_value import PREDICTORS, one_step_objectives
from activeslam.metrics import MAX_PRIOR_STD
from activeslam.models import Array, SensorModel
from activeslam.options import Configurable, Option, integer
from activeslam.planning import Objective, PerRunState, PlannerRun, PlanningProblem, PlanResult
from activeslam.refine import refine
from activeslam.scenario import MAX_CONTROL
from activeslam.specs import PlannerCapabilities, PlannerSpec

from .routes import Approach, steer


class Circular(Configurable):
    """The baseline path: the same control at every step (a circle for a unicycle), a row
    of ``U`` or a control given outright."""

    name = "circular"
    index = Option(
        "integer",
        None,
        "Row of U driven at every step (negative counts from the end); unset: row 0, or the control given.",
    )
    control = Option(
        "array",
        None,
        "Control driven at every step instead of a row of U, e.g. [1.0, 0.2]: one number per entry "
        "of the motion model's control, a row of U or inside the box of controls.",
        shape=(None,),
        magnitude=MAX_CONTROL,
    )

    def __post_init__(self) -> None:
        if self.index is not None and self.control is not None:
            raise ConfigurationError("give index or control, not both")

    def check_problem(self, problem: PlanningProblem) -> None:
        """:class:`ConfigurationError` unless ``index`` is a row of the problem's ``U``, or
        ``control`` has the motion model's control dimension and is a row of ``U`` or lies in
        the problem's box of controls (a control that is no row of ``U`` needs one: it declares what the robot
        can drive); the sweep reader calls this for each scenario before anything runs."""
        if self.control is None:
            count = problem.controls.shape[0]
            if not -count <= self.row < count:
                raise ConfigurationError(f"circular: index {self.index} is outside the {count} controls of U")
            return
        dim = problem.motion.control_dim
        if self.control.shape != (dim,):
            raise ConfigurationError(
                f"circular: control must have {dim} entries for motion model {problem.motion.name!r}, "
                f"got {self.control.tolist()}"
            )
        if np.any(np.all(problem.controls == self.control, axis=-1)) or problem.in_box(self.control):
            return
        box = problem.box
        raise ConfigurationError(
            f"circular: control {self.control.tolist()} is no row of U and "
            + (
                "the problem has no box of controls to lie in (give [controls] lower and upper)"
                if box is None
                else f"lies outside the box controls.lower = {box[0].tolist()}, "
                f"controls.upper = {box[1].tolist()}"
            )
        )

    @property
    def row(self) -> int:
        """The row of ``U`` driven when no ``control`` is given."""
        return 0 if self.index is None else self.index

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """Always ``control``, else row ``index`` of ``U`` (negative indices count from the end)."""
        started = time.perf_counter()
        integer("steps_left", steps_left, minimum=1)
        self.check_problem(problem)
        if self.control is None:
            return PlanResult.from_indices(
                problem,
                (self.row % problem.controls.shape[0],),
                objective=None,
                nodes=0,
                seconds=time.perf_counter() - started,
            )
        return PlanResult(
            self.control.copy(), self.control[np.newaxis].copy(), None, None, 0, time.perf_counter() - started
        )


@dataclass(eq=False)
class LookaheadRun(PlannerRun):
    """A look-ahead planner's run: the engine it plans this problem with."""

    engine: LookaheadEngine


class EnginePlanner(Configurable, PerRunState):
    """A planner that predicts with the look-ahead engine it is given.

    The objective is an object; the registry that builds the planner by name resolves it,
    and fills in its default objective when none is given. The engine is built once per
    run (:meth:`start`, into a :class:`LookaheadRun`) from :attr:`engine_class`, the engine
    class the planner is given; a plugin's subclass that sets another plans with that
    rollout.
    """

    objective = Option("objective", doc="What the search minimises at the end of its horizon.")
    max_memory_mb = MAX_MEMORY_MB
    max_nodes = MAX_NODES
    engine_class: ClassVar[type[LookaheadEngine]] = LookaheadEngine
    """The engine class this planner predicts with (a subclass of
    :class:`~activeslam.lookahead.LookaheadEngine` plans with another rollout)."""

    def engine_for(self, problem: PlanningProblem, objective: Objective | None = None) -> LookaheadEngine:
        """An :attr:`engine_class` engine for ``problem`` with the planner's bounds and
        ``objective`` (default the planner's)."""
        return self.engine_class(
            problem,
            self.objective if objective is None else objective,
            max_memory_mb=self.max_memory_mb,
            max_nodes=self.max_nodes,
        )

    def new_run(self, problem: PlanningProblem) -> LookaheadRun:
        """The run's engine."""
        return LookaheadRun(problem, self.engine_for(problem))

    def run_for(self, problem: PlanningProblem) -> LookaheadRun:
        """The state of the run on ``problem`` (:class:`~activeslam.planning.PerRunState`)."""
        run: LookaheadRun = self._state(problem)
        return run


class LookaheadPlanner(EnginePlanner):
    """Searches ``U^h`` exhaustively with the look-ahead engine and applies the first control.

    Subclasses choose the horizon ``h`` from the steps left (:meth:`horizon_for`); the
    engine is the run's (:class:`EnginePlanner`).
    """

    name = "lookahead"

    @abstractmethod
    def horizon_for(self, steps_left: int) -> int:
        """Steps to look ahead when ``steps_left`` steps of the horizon remain."""

    def check_run(self, problem: PlanningProblem, steps: int) -> None:
        """:class:`~activeslam.errors.SearchTooLargeError` if the search of a run's first
        decision, the deepest it makes (``steps`` left), is over the engine's ``max_nodes``."""
        self.engine_for(problem).checked_node_count(self.horizon_for(integer("steps", steps, minimum=1)))

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """The first control of the best sequence over the chosen horizon."""
        started = time.perf_counter()
        steps_left = integer("steps_left", steps_left, minimum=1)
        found = self.run_for(problem).engine.search(belief, self.horizon_for(steps_left))
        return PlanResult.from_indices(
            problem,
            found.indices,
            objective=found.objective,
            nodes=found.nodes,
            seconds=time.perf_counter() - started,
        )


class Greedy(LookaheadPlanner):
    """One-step look-ahead at every step, eq. (13) (Feder et al.)."""

    name = "greedy"

    def horizon_for(self, steps_left: int) -> int:
        """Always 1."""
        return 1


class ShrinkingMPC(LookaheadPlanner):
    """The paper's variant of MPC, eq. (17): re-plans the remaining steps at every step."""

    name = "mpc"

    def horizon_for(self, steps_left: int) -> int:
        """All the steps left."""
        return steps_left


@dataclass(eq=False)
class NStepRun(LookaheadRun):
    """``nstep``'s run: the plan of its first decision and how much of it is applied."""

    plan: PlanResult | None = None
    """The plan made at the first decision (and again wherever the steps left do not
    match what is left of it)."""
    applied: int = 0
    """Controls of ``plan`` handed out so far."""


class NStep(LookaheadPlanner):
    """Eq. (16): plans the whole horizon once, from the first belief, and applies it open loop.

    The plan is kept between decisions of one run (:class:`NStepRun`).
    """

    name = "nstep"

    def horizon_for(self, steps_left: int) -> int:
        """All the steps left (used once, at the first decision)."""
        return steps_left

    def new_run(self, problem: PlanningProblem) -> NStepRun:
        """No plan yet."""
        return NStepRun(problem, self.engine_for(problem))

    def run_for(self, problem: PlanningProblem) -> NStepRun:
        """The state of the run on ``problem``."""
        run: NStepRun = self._state(problem)
        return run

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """At the first decision, the best sequence; afterwards, its next control."""
        steps_left = integer("steps_left", steps_left, minimum=1)
        run = self.run_for(problem)
        kept = run.plan
        if kept is None or kept.sequence_indices is None or len(kept.sequence) - run.applied != steps_left:
            run.plan, run.applied = super().plan(belief, steps_left, problem), 1
            return run.plan
        started = time.perf_counter()
        remaining = kept.sequence_indices[run.applied :]
        run.applied += 1
        return PlanResult.from_indices(
            problem, remaining, objective=kept.objective, nodes=0, seconds=time.perf_counter() - started
        )


class Hybrid(LookaheadPlanner):
    """§V.D: receding horizon ``N0`` while more than ``N0`` steps are left, then shrinking."""

    name = "hybrid"
    horizon = Option("integer", 3, "N0, the steps searched while more than N0 are left.", minimum=1)

    def horizon_for(self, steps_left: int) -> int:
        """``N0`` while ``steps_left > N0``, then ``steps_left``."""
        return min(self.horizon, steps_left)


class Receding(Hybrid):
    """Classic fixed-horizon nonlinear MPC: horizon ``N0`` at every step, even near the end."""

    name = "receding"

    def horizon_for(self, steps_left: int) -> int:
        """Always ``N0``."""
        return self.horizon


class Continuous(Hybrid):
    """The hybrid's best discrete sequence, refined inside the problem's box of controls.

    At each decision: the exhaustive search of ``U^h`` (``h`` by the hybrid's rule), then
    L-BFGS-B over the whole sequence inside the box ``[lower, upper]`` on the same rollout
    objective (:func:`activeslam.refine.refine`); the first control is applied. The plan
    is never worse than the discrete optimum, and its controls need not be rows of ``U``
    (``sequence_indices`` is ``None``).
    """

    name = "continuous"
    horizon = Option(
        "integer", 3, "N0, the steps searched and refined while more than N0 are left.", minimum=1
    )
    iterations = Option("integer", 50, "Most L-BFGS-B iterations of one refinement.", minimum=1)
    tolerance = Option(
        "number",
        1e-8,
        "L-BFGS-B's ftol and gtol: the refinement stops below this relative decrease or gradient.",
        positive=True,
    )

    def check_problem(self, problem: PlanningProblem) -> None:
        """:class:`ConfigurationError` unless the problem has a box of controls."""
        if problem.box is None:
            raise ConfigurationError(
                "continuous: the problem has no box of controls; give [controls] lower and upper"
            )

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """The first control of the refined best sequence over the chosen horizon."""
        started = time.perf_counter()
        steps_left = integer("steps_left", steps_left, minimum=1)
        self.check_problem(problem)
        assert problem.box is not None
        engine = self.run_for(problem).engine
        found = engine.search(belief, self.horizon_for(steps_left))
        refined = refine(
            engine,
            belief,
            problem.controls[list(found.indices)],
            *problem.box,
            iterations=self.iterations,
            tolerance=self.tolerance,
        )
        return PlanResult(
            refined.controls[0].copy(),
            refined.controls,
            None,
            refined.objective,
            found.nodes + refined.nodes,
            time.perf_counter() - started,
            {"discrete_objective": refined.start_objective, "iterations": refined.iterations},
        )


MANY_GRID_POINTS = 100_000
"""A virtual grid of more points than this costs seconds a decision: laying one warns."""

SAME_POINT = 1e-9
"""Distance [m] within which a grid point counts as where the robot is, so as seen (a
sensor sees nothing at distance 0)."""

GRID_SPACING = Option(
    "number",
    None,
    "The virtual grid's largest spacing [m]; unset: half the sensor's max_range "
    f"({0.5 * NOMINAL_RANGE:g} m without one).",
    positive=True,
)
"""``spacing`` of the planners that lay a :class:`VirtualGrid` (``explore``, ``active``)."""
VIRTUAL_PRIOR_STD = Option(
    "number",
    None,
    "Standard deviation [m] per coordinate of a virtual landmark; unset: the problem's prior_std.",
    positive=True,
    maximum=MAX_PRIOR_STD,
)
"""``prior_std`` of the planners that expect virtual landmarks (:func:`virtual_prior_std`)."""
WHOLE_CELLS = Option(
    "boolean",
    False,
    "A grid node counts as seen only from within max_range less half its cell's diagonal, so that its "
    "whole cell was in range (a landmark between nodes is not passed over).",
)
"""``whole_cells`` of the planners that lay a :class:`VirtualGrid` (``explore``, ``active``)."""


def virtual_prior_std(problem: PlanningProblem, prior_std: float | None) -> float:
    """The standard deviation [m] of a virtual landmark: ``prior_std``, else the problem's."""
    return problem.prior_std if prior_std is None else prior_std


def grid_spacing(problem: PlanningProblem, spacing: float | None) -> float:
    """``spacing`` [m], else half the sensor's range (:func:`~activeslam.geometry.range_or_nominal`)."""
    return spacing or 0.5 * range_or_nominal(problem.sensor)


class VirtualGrid:
    """The nodes of a grid over the world's bounds and which of them the sensor has not yet
    covered: where a planner expects landmarks it has not seen (``explore``, ``active``).

    Parameters
    ----------
    points : array (k, 2)
        The grid's nodes [m], all unseen at first.
    reach : float
        The farthest [m] a node counts as seen from (besides being in the sensor's view).
    """

    def __init__(self, points: Array, reach: float = math.inf) -> None:
        self.points = points
        self.unseen = np.ones(points.shape[0], dtype=bool)
        self.reach = reach

    @classmethod
    def over(
        cls, problem: PlanningProblem, belief: Belief, spacing: float | None, *, whole_cells: bool = False
    ) -> VirtualGrid:
        """The grid (:func:`~activeslam.geometry.grid_points`) over
        :func:`~activeslam.geometry.bounds_of` the problem, at most ``spacing`` apart
        (default half :func:`~activeslam.geometry.range_or_nominal`); with ``whole_cells``
        its nodes count as seen only from within the sensor's range less ``spacing / √2``
        (every point of the bounds is that near a node)."""
        points = cls.lay(problem, bounds_of(problem, belief), spacing)
        if not whole_cells:
            return cls(points)
        return cls(points, range_or_nominal(problem.sensor) - grid_spacing(problem, spacing) / math.sqrt(2))

    @staticmethod
    def lay(problem: PlanningProblem, bounds: Array, spacing: float | None) -> Array:
        """The grid's nodes over ``bounds``, at most ``spacing`` apart (unset: half the
        sensor's range); a warning where they are more than :data:`MANY_GRID_POINTS`."""
        given, spacing = spacing, grid_spacing(problem, spacing)
        try:
            points = grid_points(bounds, spacing)
        except ConfigurationError as exc:
            if given is not None:
                raise
            raise ConfigurationError(
                f"{exc} (the option spacing is unset: half the sensor's max_range, {spacing:g} m)"
            ) from None
        if len(points) > MANY_GRID_POINTS:
            warnings.warn(
                f"spacing {spacing:g} m lays {len(points):,} grid points over the bounds "
                f"{np.asarray(bounds).tolist()}; each decision checks which of them the "
                "search sees: expect seconds a step and a large memory (a larger spacing is faster)",
                ActiveSlamWarning,
                stacklevel=2,
            )
        return points

    def mark_seen(self, pose: Array, sensor: SensorModel) -> Array:
        """Mark the nodes in the sensor's view from ``pose`` within ``reach`` (or at it) as seen; the
        ``(j, 2)`` nodes still unseen."""
        distance = np.hypot(*(self.points - pose[:2]).T)
        in_view = sensor.visible(pose, self.points) & (distance <= self.reach)
        self.unseen &= ~(in_view | (distance <= SAME_POINT))
        return self.points[self.unseen]


@dataclass(eq=False)
class ExploreRun(LookaheadRun):
    """``explore``'s run: its virtual grid and the frontier point it heads for."""

    grid: VirtualGrid | None = None
    """The virtual grid, laid at the first decision."""
    target: int | None = None
    """The grid point the robot heads for while its search sees no unseen point."""
    approach: Approach = field(default_factory=Approach)
    """How the approach to ``target`` goes (a new one with each target)."""


class Explore(Hybrid):
    """``hybrid`` over the belief's landmarks plus virtual ones where none has been seen yet.

    A relaxation of the paper's Assumption II (no new landmark will be observed): the
    planner expects a landmark at each node of a grid (:func:`~activeslam.geometry.grid_points`,
    at most ``spacing`` apart) over the world's bounds that the sensor has not yet
    covered, each with the covariance ``prior_std² I``, uncorrelated with everything, and
    searches ``U^h`` (hybrid's rule) over the real and virtual landmarks with the
    look-ahead engine. A sequence that brings a virtual landmark into view shrinks its
    prior covariance, so seeing new ground counts as information gained. Virtual
    landmarks never enter the filter.

    The grid is laid at the first decision of a run, over the problem's ``bounds`` (a
    scenario's ``[world] bounds`` or their default; for a problem without bounds,
    :func:`~activeslam.geometry.default_bounds` of the belief's landmarks and robot); a point
    counts as seen once it is in the sensor's view from the estimated pose of a decision.
    The planner keeps that record between the decisions of one run (:class:`ExploreRun`)
    and lays the grid anew for another.

    Only the unseen points in view from some node of the search tree (the engine's
    :meth:`~activeslam.lookahead.LookaheadEngine.tree` of poses) join the search, the
    ``max_virtual`` nearest of them if more: any other one is never observed in it and
    adds the same ``2·prior_std²`` to the trace of every sequence, so for an objective that
    adds over uncorrelated blocks (``trace``, ``logdet`` and their landmark variants)
    leaving it out changes no decision (up to the relative tie tolerance, which the
    constant would widen); for others (``max_eig``) the pruned search is the one made.

    Where the search sees no unseen point at all but some remain (``frontier``), the robot
    heads for one instead, steering as ``waypoints`` does (``activeslam_plugins.routes.steer``):
    the nearest, kept until it is seen, or given up after ``routes.PATIENCE`` decisions
    that bring it no nearer. Without this a short horizon stalls once the
    ground around the robot is covered.

    ``objective`` of the result is the objective of the chosen sequence on the real
    landmarks (the engine's rollout of the belief; for a frontier decision, of its one
    step); ``details`` gives ``virtual_landmarks`` (how many joined the search),
    ``frontier`` (whether the decision headed for an unseen point, then ``target``) and
    otherwise ``objective_with_virtual`` (the searched objective). With ``virtual =
    "none"`` the planner is ``hybrid``, decision for decision. An unset ``prior_std`` is
    the problem's (a scenario's ``[world] prior_std``, at which ``world_uncertainty``
    counts the landmarks not mapped).
    """

    name = "explore"
    virtual = Option(
        "choice",
        "grid",
        "The virtual map: a grid over the unseen ground, or none (hybrid).",
        choices=("grid", "none"),
    )
    spacing = GRID_SPACING
    whole_cells = WHOLE_CELLS
    prior_std = VIRTUAL_PRIOR_STD
    frontier = Option("boolean", True, "Head for the nearest unseen point where the search sees none.")
    max_virtual = Option(
        "integer",
        200,
        "Most virtual landmarks in one search (the state grows by two per landmark).",
        minimum=1,
    )

    details_doc: ClassVar[Mapping[str, str]] = {
        "virtual_landmarks": "unseen grid points the search could see, planned with",
        "frontier": "whether it headed for the nearest unseen point, the search seeing none",
        "target": "that point [m]",
        "objective_with_virtual": "the objective searched, the virtual landmarks included",
    }
    """What each entry of a decision's ``details`` says (``activeslam plan`` prints it)."""

    def check_run(self, problem: PlanningProblem, steps: int) -> None:
        """The first search's size (:meth:`LookaheadPlanner.check_run`), and the grid's
        over the problem's bounds (where it has them)."""
        super().check_run(problem, steps)
        if self.virtual == "grid" and problem.bounds is not None:
            VirtualGrid.lay(problem, problem.bounds, self.spacing)

    def new_run(self, problem: PlanningProblem) -> ExploreRun:
        """No grid yet: it is laid at the first decision, from the belief."""
        return ExploreRun(problem, self.engine_for(problem))

    def run_for(self, problem: PlanningProblem) -> ExploreRun:
        """The state of the run on ``problem``."""
        run: ExploreRun = self._state(problem)
        return run

    def virtual_landmarks(self, belief: Belief, run: ExploreRun) -> Array:
        """``(k, 2)`` the grid points still unseen, after marking those in view from the
        belief's pose as seen (the grid is laid at the run's first call)."""
        if self.virtual == "none":
            return np.empty((0, 2))
        if run.grid is None:
            run.grid = VirtualGrid.over(run.problem, belief, self.spacing, whole_cells=self.whole_cells)
        return run.grid.mark_seen(belief.robot_mean, run.problem.sensor)

    def prior_for(self, problem: PlanningProblem) -> float:
        """The standard deviation [m] of a virtual landmark (:func:`virtual_prior_std`)."""
        return virtual_prior_std(problem, self.prior_std)

    @staticmethod
    def frontier_target(pose: Array, run: ExploreRun) -> Array | None:
        """The unseen grid point the robot heads for when its search sees none: the last
        one while it is unseen and the robot keeps coming nearer to it (so that the robot
        does not dither between points at equal distance, nor circle one for ever), else
        the nearest to ``pose``; ``None`` once the last unseen point has been given up."""
        assert run.grid is not None  # laid by virtual_landmarks, before any target
        points, unseen = run.grid.points, run.grid.unseen
        if run.target is not None and run.approach.stalls(float(np.hypot(*(points[run.target] - pose[:2])))):
            unseen[run.target] = False  # given up: out of the steering's reach
        if run.target is None or not unseen[run.target]:
            left = np.flatnonzero(unseen)
            if not left.size:
                return None
            run.target = int(left[np.argmin(np.hypot(*(points[left] - pose[:2]).T))])
            run.approach = Approach()
        return points[run.target]

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """The first control of the best sequence over real plus virtual landmarks; towards
        the nearest unseen point where the search can see none (``frontier``)."""
        started = time.perf_counter()
        steps_left = integer("steps_left", steps_left, minimum=1)
        run = self.run_for(problem)
        engine = run.engine
        horizon, pose = self.horizon_for(steps_left), belief.robot_mean
        levels = engine.tree(pose, horizon)  # refused here if too large, before any change
        unseen = self.virtual_landmarks(belief, run)
        seen = np.zeros(len(unseen), dtype=bool)
        for level in levels if len(unseen) else ():
            seen |= engine.visible(level, unseen, from_any=True)
        in_view = unseen[seen]
        if len(in_view) > self.max_virtual:
            in_view = in_view[
                np.argsort(np.hypot(*(in_view - pose[:2]).T), kind="stable")[: self.max_virtual]
            ]
        details: dict[str, Any] = {"virtual_landmarks": len(in_view), "frontier": False}
        target = (
            self.frontier_target(pose, run) if self.frontier and len(unseen) and not len(in_view) else None
        )
        if target is not None:
            index = steer(problem, pose, target)
            return PlanResult.from_indices(
                problem,
                (index,),
                objective=engine.evaluate(belief, (index,)),
                nodes=1,
                seconds=time.perf_counter() - started,
                details=details | {"frontier": True, "target": target.tolist()},
            )
        found = engine.search(with_virtual_landmarks(belief, in_view, self.prior_for(problem)), horizon)
        return PlanResult.from_indices(
            problem,
            found.indices,
            objective=engine.evaluate(belief, found.indices) if len(in_view) else found.objective,
            nodes=found.nodes,
            seconds=time.perf_counter() - started,
            details=details | {"objective_with_virtual": found.objective},
        )


@dataclass(eq=False)
class AdaptiveRun(LookaheadRun):
    """``adaptive``'s run: what is left of the last deep search's plan (``keep_plan``)."""

    kept: tuple[int, ...] = ()
    """The controls left of the last deep search's plan."""
    kept_objective: float | None = None
    """That search's predicted objective."""


class Adaptive(LookaheadPlanner):
    """Looks one step ahead, and deeper only where a cheap predictor says the decision is
    contested (:mod:`activeslam.lookahead_value`).

    It computes the one-step objective of every control of ``U`` (greedy's decision), then
    the predictor from them; where the decision is contested it searches ``U^h`` with
    hybrid's horizon rule, ``h = min(max_horizon, steps left)``, and applies the first
    control of that search. ``nodes`` counts every node evaluated: the ``|U|`` of the first
    level, the predictor's own search if it runs one (``agreement``), and the deep search.
    The deep search starts again from the root: the engine keeps no tree between searches,
    and the first level is at most ``1/h`` of its nodes.

    The predictor is one of :data:`~activeslam.lookahead_value.PREDICTORS`; the default,
    ``agreement``, ranked decisions by greedy's regret best in ``docs/lookahead-value.md``.
    With ``agreement`` (0 or 1) the default threshold 0.5 deepens where the two-step search
    disagrees with greedy; with ``margin`` (≥ 0), ``0`` never deepens and a huge value
    always does. With ``keep_plan`` the plan is kept within one run (:class:`AdaptiveRun`).
    """

    name = "adaptive"
    max_horizon = Option("integer", 3, "The deepest search.", minimum=1)
    predictor = Option(
        "choice", "agreement", "What says whether a decision is contested.", choices=PREDICTORS
    )
    threshold = Option(
        "number",
        0.5,
        "Contested where the predictor is below it (margin, spread, agreement) or above it (the others).",
    )
    keep_plan = Option(
        "boolean",
        False,
        "Where a decision is not contested, apply the next control left of the last deep search's plan.",
    )

    def horizon_for(self, steps_left: int) -> int:
        """The deepest search: ``max_horizon`` while more steps are left, then the steps left."""
        return min(self.max_horizon, steps_left)

    def new_run(self, problem: PlanningProblem) -> AdaptiveRun:
        """No plan kept yet."""
        return AdaptiveRun(problem, self.engine_for(problem))

    def run_for(self, problem: PlanningProblem) -> AdaptiveRun:
        """The state of the run on ``problem``."""
        run: AdaptiveRun = self._state(problem)
        return run

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """Greedy's control, or the first of the deep search where the decision is contested."""
        started = time.perf_counter()
        steps_left = integer("steps_left", steps_left, minimum=1)
        run = self.run_for(problem)
        engine = run.engine
        values = one_step_objectives(engine, belief)
        best = engine.least(values)
        indices: tuple[int, ...] = (best,)
        objective: float | None = float(values[best])
        nodes = len(values)
        deepest = self.horizon_for(steps_left)
        kept = run.kept if self.keep_plan and len(run.kept) <= steps_left else ()
        if deepest > 1:
            value = self.predictor.measure(engine, belief, values)
            nodes += (
                engine.node_count(self.predictor.searched_horizon) if self.predictor.searched_horizon else 0
            )
            if self.predictor.contested(value, self.threshold):
                found = engine.search(belief, deepest)
                indices, objective, nodes = found.indices, found.objective, nodes + found.nodes
                kept, run.kept_objective = found.indices, found.objective
            elif kept:
                indices, objective = kept, run.kept_objective
        run.kept = kept[1:] if kept else ()
        return PlanResult.from_indices(
            problem, indices, objective=objective, nodes=nodes, seconds=time.perf_counter() - started
        )


LOOKS_AHEAD = PlannerCapabilities(looks_ahead=True, stochastic=False, uses_objective=True)


@hookimpl
def activeslam_register_planners() -> list[PlannerSpec]:
    """The built-in planners."""
    return [
        PlannerSpec(
            "circular",
            Circular,
            "baseline: one constant control, a row of U (option index) or given (option control)",
            PlannerCapabilities(looks_ahead=False, stochastic=False),
        ),
        PlannerSpec("greedy", Greedy, "one-step look-ahead at every step, eq. (13)", LOOKS_AHEAD),
        PlannerSpec(
            "nstep", NStep, "N-step plan from the first belief, applied open loop, eq. (16)", LOOKS_AHEAD
        ),
        PlannerSpec("mpc", ShrinkingMPC, "the paper's shrinking-horizon MPC, eq. (17)", LOOKS_AHEAD),
        PlannerSpec(
            "hybrid", Hybrid, "receding horizon N0 (option horizon), then shrinking, §V.D", LOOKS_AHEAD
        ),
        PlannerSpec("receding", Receding, "fixed-horizon MPC with horizon N0 (option horizon)", LOOKS_AHEAD),
        PlannerSpec(
            "continuous",
            Continuous,
            "hybrid's discrete plan refined inside the box of controls by L-BFGS-B",
            PlannerCapabilities(looks_ahead=True, stochastic=False, uses_objective=True, discrete=False),
        ),
        PlannerSpec(
            "explore",
            Explore,
            "hybrid over the belief's landmarks plus virtual ones on the unseen ground (options "
            "virtual, spacing, prior_std)",
            LOOKS_AHEAD,
        ),
        PlannerSpec(
            "adaptive",
            Adaptive,
            "one step ahead, deeper (to max_horizon) where a predictor says the decision is contested",
            LOOKS_AHEAD,
        ),
    ]
