"""Built-in exploration baselines: planners that follow a route instead of predicting covariances.

``waypoints`` follows a given list of points; ``lawnmower`` covers the world's bounds with a
boustrophedon (back-and-forth lanes) that it turns into waypoints at its first decision.
Both steer towards their waypoints one step at a time, in the spirit of Bailey and Nieto's
EKF-SLAM simulator (which turns the heading towards the waypoint at a limited rate): at
each decision, the row of ``U`` whose noise-free one-step prediction of the estimated pose
ends closest to the current waypoint, the heading breaking ties (:func:`steer`). They
look nothing ahead, so they map whatever the route passes, which
is what a planner that expects landmarks (``explore``) is measured against.
"""

from __future__ import annotations

import math
import time
from abc import abstractmethod
from dataclasses import dataclass, field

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
from activeslam.models import Array, wrap_angle
from activeslam.options import Configurable, Option, integer
from activeslam.planning import PerRunState, PlannerRun, PlanningProblem, PlanResult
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
    current: int = 0
    """Index of the current waypoint."""
    approach: Approach = field(default_factory=Approach)
    """How the approach to the current waypoint goes (a new one with each waypoint)."""


class RouteFollower(Configurable, PerRunState):
    """Steers towards the current waypoint of a route, taking the next one within ``reach``.

    The route is laid at the first decision of a run and, with the index of the current
    waypoint, kept between its decisions (:class:`RouteRun`); another run starts the route
    again. A waypoint the robot comes no nearer to in :data:`PATIENCE` decisions is passed
    over, as if reached.
    """

    name = "route"
    reach = Option(
        "number",
        None,
        "Take the next waypoint within this distance [m] of the current one; unset: half the "
        f"sensor's max_range ({ARRIVAL_WITHOUT_RANGE:g} m without one).",
        positive=True,
    )
    loop = Option(
        "boolean", True, "After the last waypoint, start again from the first (else keep to the last)."
    )

    @abstractmethod
    def route(self, belief: Belief, problem: PlanningProblem) -> Array:
        """The ``(k ≥ 1, 2)`` waypoints followed, in order."""

    def reach_for(self, problem: PlanningProblem) -> float:
        """``reach``, or its default for the problem's sensor."""
        return arrival_distance(problem.sensor) if self.reach is None else self.reach

    def following(self, index: int, count: int) -> int:
        """The waypoint after ``index`` of ``count``: the first again after the last with
        ``loop``, else the last kept."""
        return (index + 1) % count if self.loop else min(index + 1, count - 1)

    def new_run(self, problem: PlanningProblem) -> RouteRun:
        """No route yet: it is laid at the first decision, from the belief."""
        return RouteRun(problem)

    def run_for(self, problem: PlanningProblem) -> RouteRun:
        """The state of the run on ``problem``."""
        run: RouteRun = self._state(problem)
        return run

    def advance(self, position: Array, points: Array, reach: float, current: int) -> int:
        """The current waypoint after skipping, from ``current``, each within ``reach`` of
        ``position``: at most one pass over the route, and never past the last without ``loop``."""
        count = len(points)
        for _ in range(count):
            after = self.following(current, count)
            if np.linalg.norm(points[current] - position) > reach or after == current:
                break
            current = after
        return current

    def plan(self, belief: Belief, steps_left: int, problem: PlanningProblem) -> PlanResult:
        """:func:`steer` from the estimated pose towards the current waypoint;
        ``details["waypoint"]`` is the waypoint's index."""
        started = time.perf_counter()
        integer("steps_left", steps_left, minimum=1)
        pose, run = belief.robot_mean, self.run_for(problem)
        if run.route is None:
            run.route = self.route(belief, problem)
        points, current = run.route, run.current
        run.current = self.advance(pose[:2], points, self.reach_for(problem), current)
        if run.current != current:
            run.approach = Approach()
        if run.approach.stalls(float(np.linalg.norm(points[run.current] - pose[:2]))):
            run.current, run.approach = self.following(run.current, len(points)), Approach()
        best = steer(problem, pose, points[run.current])
        return PlanResult.from_indices(
            problem,
            (best,),
            objective=None,
            nodes=0,
            seconds=time.perf_counter() - started,
            details={"waypoint": run.current},
        )


class Waypoints(RouteFollower):
    """Follows a fixed list of waypoints, as Bailey and Nieto's EKF-SLAM simulator does."""

    name = "waypoints"
    waypoints = Option(
        "array",
        doc="The [x, y] points [m] to visit, in order (at least one).",
        shape=(None, 2),
        magnitude=MAX_COORDINATE,
    )

    def __post_init__(self) -> None:
        if self.waypoints.shape[0] == 0:
            raise ConfigurationError("waypoints must hold at least one [x, y] point, got none")

    def route(self, belief: Belief, problem: PlanningProblem) -> Array:
        """The given waypoints."""
        return self.waypoints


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
            "baseline: steers towards each of a list of waypoints in turn (options waypoints, reach, loop)",
            ROUTE,
        ),
        PlannerSpec(
            "lawnmower",
            Lawnmower,
            "baseline: a boustrophedon over the world's bounds (options spacing, reach, loop)",
            ROUTE,
        ),
    ]
