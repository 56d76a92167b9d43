"""The geometry of a world to explore: its bounds, grids over it, and maps that expect
landmarks where none has been seen.

Lengths that scale with the sensor's range (how far the default bounds reach beyond the
landmarks, a planner's spacings) take :data:`NOMINAL_RANGE` for a sensor without a
``max_range`` (:func:`~activeslam.models.max_range_of`): the one place that says what
"no range" stands for.
"""

from __future__ import annotations

import math

import numpy as np

from .belief import Belief
from .errors import ConfigurationError
from .models import LANDMARK_DIM, Array, SensorModel, max_range_of
from .planning import PlanningProblem

NOMINAL_RANGE = 10.0
"""The range [m] that stands in for the ``max_range`` of a sensor without one (unlimited)
wherever a length scales with the range (:func:`range_or_nominal`): the default bounds
reach this far beyond the landmarks, and a planner's spacing that is a fraction of the
range is that fraction of it."""
ARRIVAL_WITHOUT_RANGE = 1.0
"""The distance [m] within which a point steered to counts as reached for a sensor
without a ``max_range`` (otherwise half the range): an unlimited sensor sees everything
from anywhere, so no fraction of :data:`NOMINAL_RANGE` is a natural one."""

MAX_GRID_POINTS = 1_000_000
"""Most nodes of a :func:`grid_points` grid (8 bytes · 2 each, and a state of 2 each for
the points a search takes)."""
GRID_SLACK = 1e-9
"""Relative slack of :func:`grid_points` on a side that is a whole number of spacings, so
that rounding does not add a gap."""


def range_or_nominal(sensor: SensorModel) -> float:
    """The sensor's ``max_range`` [m], or :data:`NOMINAL_RANGE` for a sensor without one."""
    reach = max_range_of(sensor)
    return NOMINAL_RANGE if reach is None else reach


def arrival_distance(sensor: SensorModel) -> float:
    """Within what distance [m] a point steered to counts as reached: half the sensor's
    ``max_range``, or :data:`ARRIVAL_WITHOUT_RANGE` for a sensor without one."""
    reach = max_range_of(sensor)
    return ARRIVAL_WITHOUT_RANGE if reach is None else 0.5 * reach


def default_bounds(landmarks: Array, pose: Array, sensor: SensorModel) -> Array:
    """The bounding box of the landmarks and the robot's position, grown on every side by
    :func:`range_or_nominal` of the sensor: the area from which a landmark can be seen."""
    points = np.vstack([np.reshape(landmarks, (-1, 2)), pose[None, :2]])
    margin = range_or_nominal(sensor)
    return np.array([points.min(axis=0) - margin, points.max(axis=0) + margin])


def grid_points(bounds: Array, spacing: float) -> Array:
    """``(k, 2)`` the nodes of a grid over ``bounds`` (``[[x_min, y_min], [x_max, y_max]]``),
    row by row: evenly spaced along each axis, at most ``spacing`` [m] apart, both edges
    included, so that every point of the bounds is within ``spacing / √2`` of a node and a
    landmark on an edge has a node beside it. :class:`ConfigurationError` naming the
    spacing where the grid would have more than :data:`MAX_GRID_POINTS` nodes."""
    bounds = np.asarray(bounds, dtype=float)
    gaps = [max(1, math.ceil(float(side) / spacing * (1 - GRID_SLACK))) for side in bounds[1] - bounds[0]]
    if (gaps[0] + 1) * (gaps[1] + 1) > MAX_GRID_POINTS:
        raise ConfigurationError(
            f"spacing {spacing:g} m lays more than {MAX_GRID_POINTS:,} grid points over the bounds "
            f"{bounds.tolist()}; give a larger spacing"
        )
    axes = [
        np.linspace(low, high, count + 1) for low, high, count in zip(bounds[0], bounds[1], gaps, strict=True)
    ]
    xs, ys = np.meshgrid(*axes)
    return np.column_stack([xs.ravel(), ys.ravel()])


def bounds_of(problem: PlanningProblem, belief: Belief) -> Array:
    """The problem's ``bounds``, or for a problem without them :func:`default_bounds` of
    the belief's landmarks and robot: the area a planner that covers the world works in."""
    if problem.bounds is not None:
        return problem.bounds
    return default_bounds(belief.landmark_means, belief.robot_mean, problem.sensor)


def with_virtual_landmarks(belief: Belief, points: Array, prior_std: float) -> Belief:
    """``belief`` with a landmark added at each of ``points`` (``(k, 2)``), each with the
    covariance ``prior_std² I``, uncorrelated with every other state: a map that expects
    landmarks there. Their ids are below every id of ``belief`` (and below 0), so they
    never name a real landmark."""
    points = np.reshape(np.asarray(points, dtype=float), (-1, 2))
    if points.shape[0] == 0:
        return belief
    n, k = belief.num_states, points.shape[0]
    cov = np.zeros((n + LANDMARK_DIM * k, n + LANDMARK_DIM * k))
    cov[:n, :n] = belief.cov
    cov[n:, n:] = prior_std**2 * np.eye(LANDMARK_DIM * k)
    first = min((0, *belief.landmark_ids)) - 1
    ids = belief.landmark_ids + tuple(range(first, first - k, -1))
    return Belief(np.concatenate([belief.mean, points.ravel()]), cov, ids)
