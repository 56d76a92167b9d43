"""Numerical helpers and the named tolerances of the conformance kit.

The project's own tests use the same helpers and tolerances, so there is one definition
of "equals finite differences" and "positive semi-definite".
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from numpy.typing import ArrayLike

from ..models import Array, wrap_angle
from ..numerics import PSD_TOLERANCE, SYMMETRY_TOLERANCE, is_psd, is_symmetric

__all__ = [
    "BATCH_TOLERANCE",
    "DIAGONAL_WEIGHTS_TOLERANCE",
    "FINITE_DIFFERENCE_STEP",
    "JACOBIAN_TOLERANCE",
    "MONOTONE_TOLERANCE",
    "PSD_TOLERANCE",
    "ROLLOUT_TOLERANCE",
    "ROUND_TRIP_TOLERANCE",
    "SYMMETRY_TOLERANCE",
    "is_psd",
    "is_symmetric",
    "numerical_jacobian",
    "wrapped_heading_difference",
]

FINITE_DIFFERENCE_STEP = 1e-6
"""Central-difference step for checking Jacobians."""

JACOBIAN_TOLERANCE = 1e-5
"""Agreement of an analytic Jacobian with central differences, absolute and relative."""

BATCH_TOLERANCE = 1e-12
"""Agreement, absolute and relative, of one element of a batched call with the single call."""

ROUND_TRIP_TOLERANCE = 1e-9
"""Agreement, relative to ``max(1, |landmark|)``, of a landmark with the inverse of its
observation."""

ROLLOUT_TOLERANCE = 1e-9
"""Relative agreement of a planner's predicted objective with the engine's rollout."""

DIAGONAL_WEIGHTS_TOLERANCE = 1e-12
"""Agreement, absolute and relative, of ``w · diag(P)`` with an objective ``f(P)`` whose
``diagonal_weights`` are ``w``: round-off only."""

MONOTONE_TOLERANCE = 1e-9
"""Slack, relative to ``max(1, |f(A)|, |f(B)|)``, allowed in ``f(A) ≤ f(B)`` for ``A ⪯ B``."""


def wrapped_heading_difference(a: Array, b: Array) -> Array:
    """``a − b`` of poses ``[..., 3]`` with the heading difference wrapped to (−π, π]."""
    difference = np.asarray(a, dtype=float) - np.asarray(b, dtype=float)
    difference[..., 2] = wrap_angle(difference[..., 2])
    return difference


def numerical_jacobian(
    function: Callable[[Array], ArrayLike],
    at: ArrayLike,
    *,
    difference: Callable[[Array, Array], ArrayLike] | None = None,
    step: float = FINITE_DIFFERENCE_STEP,
) -> Array:
    """Central differences of ``function`` at ``at``: shape ``output.shape + at.shape``.

    ``difference(plus, minus)`` is how two outputs are subtracted (default ``plus − minus``);
    pass a wrapping difference for angular outputs, such as a sensor's ``residual``.
    """
    if not step > 0.0:
        raise ValueError(f"step must be positive, got {step}")
    point = np.asarray(at, dtype=float)
    base = np.asarray(function(point), dtype=float)
    subtract = difference if difference is not None else np.subtract
    result = np.empty(base.shape + point.shape)
    for index in np.ndindex(point.shape):
        offset = np.zeros_like(point)
        offset[index] = step
        plus = np.asarray(function(point + offset), dtype=float)
        minus = np.asarray(function(point - offset), dtype=float)
        result[(..., *index)] = np.asarray(subtract(plus, minus), dtype=float) / (2.0 * step)
    return result
