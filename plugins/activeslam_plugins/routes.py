"""Built-in exploration baselines: planners that follow a route instead of predicting covariances.

``waypoints`` follows a given list of points; ``lawnmower`` covers the world's bounds with a
boustrophedon (back-and-forth lanes) that it turns into waypoints at its first decision.
Both steer towards their waypoints one step at a time, in the spirit of Bailey and Nieto's
EKF-SLAM simulator (which turns the heading towards the waypoint at a limited rate): at
each decision, the row of ``U`` whose noise-free one-step prediction of the estimated pose
ends closest to the current waypoint, the heading breaking ties (:func:`steer`); or, on a
vehicle with a steering controller of its own (:class:`~activeslam.models.SteeredMotion`,
the ``bicycle``'s, which is his), that controller's control. They
look nothing ahead, so they map whatever the route passes, which
is what a planner that expects landmarks (``explore``) is measured against.
"""

from __future__ import annotations

import math
import time
from abc import abstractmethod
from dataclasses import dataclass, field
from types import MappingProxyType

import numpy as np

from activeslam import hookimpl
from activeslam.belief import Belief
from activeslam.errors import ConfigurationError
from activeslam.geometry import (
    ARRIVAL_WITHOUT_RANGE,
    NOMINAL_RANGE,
    arrival_distance,
    bounds_of,
    range_or_nominal,
)
from activeslam.lookahead import TIE_TOLERANCE, LookaheadEngine, next_poses, one_level
from activeslam.models import Array, SteeredMotion, wrap_angle
from activeslam.options import Configurable, Option, integer
from activeslam.planning import PerRunState, PlannerRun, PlanningProblem, PlanResult, Route
from activeslam.scenario import MAX_COORDINATE
from activeslam.specs import PlannerCapabilities, PlannerSpec

LANE_TOLERANCE = 1e-9
"""Relative slack on whether the last lane fits inside the bounds, so that a height that
is a whole number of spacings plus a half keeps its lane on the edge despite rounding."""


def steer(problem: PlanningProblem, pose: Array, target: Array) -> int:
    """The row of ``U`` whose noise-free step from ``pose`` ends closest to ``target``.

    Ties (within the look-ahead engine's :data:`~activeslam.lookahead.TIE_TOLERANCE`) go
    to the control whose predicted heading points most nearly at ``target``, then to the
    first row. The second rule matters where the turn does not move the next position (an
    ``odometry`` increment turns after it moves): there every control of the same
    translation ends at the same point, and only the heading steers.
    """
    predicted = next_poses(
        problem.motion, np.asarray(pose, dtype=float)[None, :], *one_level(1, problem.controls)
    )
    offsets = target - predicted[:, :2]
    distances = np.linalg.norm(offsets, axis=1)
    nearest = distances <= distances.min() * (1.0 + TIE_TOLERANCE)
    bearings = np.abs(wrap_angle(np.arctan2(offsets[:, 1], offsets[:, 0]) - predicted[:, 2]))
    return LookaheadEngine.least(np.where(nearest, bearings, np.inf))


PATIENCE = 20
"""Decisions a robot steering one step at a time towards a point may go without getting
nearer to it before the point is given up: such steering can circle a point it cannot
reach (one inside its turning circle, say) for ever."""
MAX_LANES = 100_000
"""Most lanes of a :func:`boustrophedon`."""


class Approach:
    """How steering towards one point goes: the nearest the robot has come to it, and the
    decisions since it last came nearer."""

    def __init__(self) -> None:
        self.nearest, self.stalled = math.inf, 0

    def stalls(self, distance: float) -> bool:
        """Record a decision at ``distance`` from the point; whether :data:`PATIENCE`
        decisions have now passed without coming nearer (the point is then to be given up)."""
        if distance < self.nearest:
            self.nearest, self.stalled = distance, 0
        else:
            self.stalled += 1
        return self.stalled > PATIENCE


@dataclass(eq=False)
class RouteRun(PlannerRun):
    """A route follower's run: the route, laid at the first decision, and where on it
    the robot is."""

    route: Array | None = None
    """The ``(k, 2)`` waypoints followed."""
    passes: int | None = None
    """Passes over the route before the last waypoint is kept; ``None``: for ever."""
    reach: float = math.inf
    """Distance [m] within which the current waypoint counts as reached."""
    current: int = 0
    """Index of the current waypoint."""
    lap: int = 0
    """Passes over the route completed."""
    control: Array | None = None
    """The control last chosen, where the vehicle's own controller steers (it turns from it)."""
    approach: Approach = field(default_factory=Approach)
    """How the approach to the current waypoint goes (a new one with each waypoint)."""

    def following(self) -> int:
        """The waypoint after the current one: the first again after the last while passes
        remain (counting this one), else the last kept."""
        assert self.route is not None
        if self.current + 1 < len(self.route):
            return self.current + 1
        if self.passes is None or self.lap + 1 < self.passes:
            return 0
        return self.current

    def take_next(self) -> bool:
        """Move on to :meth:`following`; whether the current waypoint changed."""
        after = self.following()
        if after == self.current:
            return False
        self.lap += after < self.current
        self.current, self.approach = after, Approach()
        return True


class RouteFollower(Configurable, PerRunState):
    """Steers towards the current waypoint of a route, taking the next one within ``reach``.

    The route is laid at the first decision of a run and, with the index of the current
    waypoint, kept between its decisions (:class:`RouteRun`); another run starts the route
    again. Steering is the vehicle's own controller where the motion model has one
    (:class:`~activeslam.models.SteeredMotion`), else :func:`steer`; with :func:`steer`, a
    waypoint the robot comes no nearer to in :data:`PATIENCE` decisions is passed over, as
    if reached.
    """

    name = "route"
    reach = Option(
        "number",
        None,
        "Take the next waypoint within this distance [m] of the current one; unset: half the "
        f"sensor's max_range ({ARRIVAL_WITHOUT_RANGE:g} m without one).",
        positive=True,
        maximum=MAX_COORDINATE,
    )
    loop = Option(
        "boolean", True, "After the last waypoint, start again from the first (else keep to the last)."
    )

    @abstractmethod
    def route(self, belief: Belief, problem: PlanningProblem) -> Array:
        """The ``(k ≥ 1, 2)`` waypoints followed, in order."""

    def check_problem(self, problem: PlanningProblem) -> None:
        """Where the vehicle steers itself, every control its steering can choose must lie
        in the problem's box of controls: else a run would fail part way, at the first
        sharp turn."""
        if not isinstance(problem.motion, SteeredMotion):
            return
        lower, upper = problem.motion.steering_box()
        if not (problem.in_box(lower) and problem.in_box(upper)):
            box = "none" if problem.box is None else f"{problem.box[0].tolist()} to {problem.box[1].tolist()}"
            raise ConfigurationError(
                f"{self.name}: motion model {problem.motion.name!r} steers itself with controls from "
                f"{lower.tolist()} to {upper.tolist()} (its speed and ±max_steer), which must lie in "
                f"[controls] lower/upper (the box of controls); the scenario's box is {box}"
            )

    def passes_for(self, problem: PlanningProblem) -> int | None:
        """Passes over the route before the last waypoint is kept (``None``: for ever), as
        ``loop`` says."""
        return None if self.loop else 1

    def reach_for(self, problem: PlanningProblem) -> float:
        """``reach``, or its default for the problem's sensor."""
        return arrival_distance(problem.sensor) if self.reach is None else self.reach

    def new_run(self, problem: PlanningProblem) -> RouteRun:
        """No route yet: it is laid at the first decision, from the belief."""
        return RouteRun(problem)

    def run_for(self, problem: PlanningProblem) -> RouteRun:
        """The state of the run on ``problem``."""
        run: RouteRun = self._state(problem)
        return run

    @staticmethod
    def advance(run: RouteRun, position: Array) -> None:
        """Skip, from the current waypoint, each within ``run.reach`` of ``position``: at
        most one pass over the route, and never past the last of the last pass."""
        assert run.route is not None
        for _ in range(len(run.route)):
            if np.linalg.norm(run.route[run.current] - position) > run.reach or not run.take_next():
                break

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """Steer from the estimated pose towards the current waypoint (:class:`RouteFollower`);
        ``details["waypoint"]`` is the waypoint's index."""
        started = time.perf_counter()
        integer("steps_left", steps_left, minimum=1)
        pose, run = belief.robot_mean, self.run_for(problem)
        if run.route is None:
            run.route = self.route(belief, problem)
            run.passes, run.reach = self.passes_for(problem), self.reach_for(problem)
        self.advance(run, pose[:2])
        target, details = run.route[run.current], {"waypoint": run.current}
        if isinstance(problem.motion, SteeredMotion):
            run.control = problem.motion.steer_towards(pose, target, run.control)
            return PlanResult(
                run.control.copy(),
                run.control[None, :].copy(),
                None,
                None,
                0,
                time.perf_counter() - started,
                MappingProxyType(details),
            )
        if run.approach.stalls(float(np.linalg.norm(target - pose[:2]))):
            run.take_next()
            details["waypoint"] = run.current
        best = steer(problem, pose, run.route[run.current])
        return PlanResult.from_indices(
            problem, (best,), objective=None, nodes=0, seconds=time.perf_counter() - started, details=details
        )


class Waypoints(RouteFollower):
    """Follows a list of waypoints, as Bailey and Nieto's EKF-SLAM simulator does: its own,
    or the scenario's ``[route]``."""

    name = "waypoints"
    waypoints = Option(
        "array",
        None,
        "The [x, y] points [m] to visit, in order (at least one); unset: the scenario's route, "
        "with its loops (else as loop says) and its reach (unless reach is given).",
        shape=(None, 2),
        magnitude=MAX_COORDINATE,
    )

    def __post_init__(self) -> None:
        if self.waypoints is not None and self.waypoints.shape[0] == 0:
            raise ConfigurationError("waypoints must hold at least one [x, y] point, got none")

    def check_problem(self, problem: PlanningProblem) -> None:
        """Without waypoints of its own, the problem must have a route; and a vehicle that
        steers itself, a box of controls that holds its steering."""
        super().check_problem(problem)
        if self.waypoints is None and problem.route is None:
            raise ConfigurationError(
                "waypoints: give the planner waypoints (-o waypoints=[[x, y], ...]) "
                "or a scenario with a [route]"
            )

    def scenario_route(self, problem: PlanningProblem) -> Route | None:
        """The problem's route, where the planner has no waypoints of its own."""
        return problem.route if self.waypoints is None else None

    def route(self, belief: Belief, problem: PlanningProblem) -> Array:
        """The given waypoints, else the scenario's."""
        self.check_problem(problem)
        given = self.scenario_route(problem)
        return self.waypoints if given is None else given.waypoints

    def passes_for(self, problem: PlanningProblem) -> int | None:
        """The scenario route's ``loops`` where it is followed and gives them, else as ``loop`` says."""
        given = self.scenario_route(problem)
        if given is not None and given.loops is not None:
            return given.loops
        return super().passes_for(problem)

    def reach_for(self, problem: PlanningProblem) -> float:
        """``reach``, else the scenario route's where it is followed, else its default."""
        given = self.scenario_route(problem)
        if self.reach is None and given is not None and given.reach is not None:
            return given.reach
        return super().reach_for(problem)


def boustrophedon(bounds: Array, spacing: float, start: Array) -> Array:
    """The ``(2·lanes, 2)`` waypoints of back-and-forth lanes along x over ``bounds``
    (``[[x_min, y_min], [x_max, y_max]]``), both ends of each lane, from the corner of the
    bounds nearest ``start`` (the first of equally near corners in the order
    ``(x_min, y_min)``, ``(x_max, y_min)``, ``(x_min, y_max)``, ``(x_max, y_max)``).

    The lanes lie ``spacing/2``, ``3·spacing/2``, … from the starting corner's side of the
    bounds, as many as fit inside them; at least one, at the middle where none fits.
    """
    low, high = bounds[0], bounds[1]
    corners = np.array([[x, y] for y in (low[1], high[1]) for x in (low[0], high[0])])
    corner = corners[int(np.argmin(np.linalg.norm(corners - start[:2], axis=1)))]
    height = high[1] - low[1]
    lanes = math.floor(height / spacing + 0.5 + LANE_TOLERANCE)
    if lanes > MAX_LANES:
        raise ConfigurationError(
            f"spacing {spacing:g} m lays more than {MAX_LANES:,} lanes over the bounds {bounds.tolist()}; "
            "give a larger spacing"
        )
    offsets = spacing * (np.arange(lanes) + 0.5) if lanes else np.array([0.5 * height])
    ys = low[1] + offsets if corner[1] == low[1] else high[1] - offsets
    near, far = corner[0], low[0] + high[0] - corner[0]
    ends = [(near, far) if lane % 2 == 0 else (far, near) for lane in range(len(ys))]
    return np.array([[x, y] for (first, second), y in zip(ends, ys, strict=True) for x in (first, second)])


class Lawnmower(RouteFollower):
    """Covers the world's bounds with a boustrophedon, lanes along x, steering as ``waypoints``.

    The lanes (:func:`boustrophedon`) are laid at the first decision over the problem's
    ``bounds``, else over :func:`~activeslam.geometry.default_bounds` of the belief's
    landmarks and robot, from the corner nearest the robot, and kept for the run.
    """

    name = "lawnmower"
    spacing = Option(
        "number",
        None,
        f"Distance [m] between lanes; unset: the sensor's max_range ({NOMINAL_RANGE:g} m without one).",
        positive=True,
    )

    def route(self, belief: Belief, problem: PlanningProblem) -> Array:
        """The lanes' waypoints over the problem's bounds, from the corner nearest the robot."""
        spacing = range_or_nominal(problem.sensor) if self.spacing is None else self.spacing
        return boustrophedon(bounds_of(problem, belief), spacing, belief.robot_mean)


ROUTE = PlannerCapabilities(looks_ahead=False, stochastic=False)


@hookimpl
def activeslam_register_planners() -> list[PlannerSpec]:
    """The exploration baselines."""
    return [
        PlannerSpec(
            "waypoints",
            Waypoints,
            "baseline: steers towards each of a list of waypoints in turn, its own or the scenario's route "
            "(options waypoints, reach, loop)",
            ROUTE,
        ),
        PlannerSpec(
            "lawnmower",
            Lawnmower,
            "baseline: a boustrophedon over the world's bounds (options spacing, reach, loop)",
            ROUTE,
        ),
    ]
