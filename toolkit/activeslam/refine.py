"""Refine a control sequence inside a box of controls: the second stage of a
planner that searches ``U`` first.

The objective is the look-ahead engine's zero-innovation rollout of the whole sequence
(:meth:`~activeslam.lookahead.LookaheadEngine.evaluate_controls`), minimised over the
``L × control_dim`` controls inside the box by L-BFGS-B (:func:`scipy.optimize.minimize`).

Model-agnostic gradients: forward differences, all ``L · control_dim`` perturbed sequences
and the current one rolled out together, as one batch of ``L`` engine steps. The models
are called as the filter calls them; no derivative of theirs is needed beyond the
Jacobians the filter already uses, and no copy of the filter's algebra exists here.

Where the visible landmarks change the objective jumps. The gradient is that of the smooth
piece the current iterate lies on: the perturbed sequences observe, at every step, the
landmarks the current sequence observes. Values are always exact (visibility re-evaluated
at every point the line search tries), so a step into another piece is accepted only if
its exact value is lower; the result is the better of the start and the end by exact value.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cache

import numpy as np
from scipy.optimize import Bounds, minimize
from threadpoolctl import ThreadpoolController

from .belief import Belief
from .lookahead import LookaheadEngine
from .models import Array

RELATIVE_STEP = float(np.sqrt(np.finfo(float).eps))
"""Finite-difference step relative to ``max(1, |u|)``, scipy's own ``2-point`` choice."""


@cache
def _blas() -> ThreadpoolController:
    """The process's BLAS pools, inspected once (a few milliseconds; limiting is then cheap)."""
    return ThreadpoolController()


@dataclass(frozen=True)
class Refinement:
    """The sequence a refinement returns, never worse than where it started."""

    controls: Array
    """``(L, control_dim)`` inside the box."""
    objective: float
    """The engine's exact rollout objective of ``controls``."""
    start_objective: float
    """The same of the starting sequence."""
    iterations: int
    """L-BFGS-B iterations."""
    rollouts: int
    """Batched rollouts (value and gradient together) evaluated."""
    nodes: int
    """Predicted filter steps evaluated: rollouts × batch × ``L``."""


def value_and_gradient(
    engine: LookaheadEngine, belief: Belief, sequence: Array, lower: Array, upper: Array
) -> tuple[float, Array]:
    """The rollout objective of ``sequence`` (``(L, control_dim)``) and its gradient on the
    smooth piece the sequence lies on, in one batched rollout.

    Forward differences with the landmarks each step observes fixed to the sequence's own
    (so a perturbation across a range limit does not turn the jump into a derivative);
    inward at the upper bound; zero for an entry the box ``[lower, upper]`` fixes. A
    non-finite value gives ``inf`` and a zero gradient (L-BFGS-B's line search backs off).
    """
    x = np.asarray(sequence, dtype=float).ravel()
    length, dim = np.shape(sequence)
    high = np.tile(upper, length)
    free = np.flatnonzero(np.tile(lower, length) < high)
    batch = 1 + free.size
    seen = engine.visible(engine.walk(belief.robot_mean, x.reshape(1, length, dim))[0], belief.landmark_means)
    steps = RELATIVE_STEP * np.maximum(1.0, np.abs(x[free]))
    steps = np.where(x[free] + steps > high[free], -steps, steps)
    points = np.repeat(x[None], batch, axis=0)
    points[1 + np.arange(free.size), free] += steps
    values = engine.evaluate_controls(
        belief, points.reshape(batch, length, dim), np.broadcast_to(seen, (batch, *seen.shape))
    )
    gradient = np.zeros_like(x)
    if not np.all(np.isfinite(values)):
        return np.inf, gradient.reshape(length, dim)
    gradient[free] = (values[1:] - values[0]) / steps
    return float(values[0]), gradient.reshape(length, dim)


def refine(
    engine: LookaheadEngine,
    belief: Belief,
    start: Array,
    lower: Array,
    upper: Array,
    *,
    iterations: int = 50,
    tolerance: float = 1e-8,
) -> Refinement:
    """Minimise the rollout objective over sequences in ``[lower, upper]^L`` from ``start``.

    ``tolerance`` is L-BFGS-B's ``ftol`` (relative decrease per iteration) and ``gtol``
    (largest projected gradient entry); ``iterations`` its ``maxiter``.
    """
    start = np.asarray(start, dtype=float)
    length, dim = start.shape
    low, high = np.tile(lower, length), np.tile(upper, length)
    free = np.flatnonzero(low < high)
    nodes = 0

    def objective(x: Array) -> tuple[float, Array]:
        nonlocal nodes
        nodes += (1 + free.size) * length
        value, gradient = value_and_gradient(engine, belief, x.reshape(length, dim), lower, upper)
        return value, gradient.ravel()

    flat, steps, rollouts = start.ravel(), 0, 0
    if free.size:  # else the box is one point: nothing to refine
        # L-BFGS-B's BLAS calls work on vectors of L · control_dim entries, where a pool of
        # threads only costs: on a busy 2-core machine 4× the whole decision's time.
        with _blas().limit(limits=1, user_api="blas"):
            found = minimize(
                objective,
                flat,
                jac=True,
                method="L-BFGS-B",
                bounds=Bounds(low, high),
                options={"maxiter": iterations, "ftol": tolerance, "gtol": tolerance},
            )
        flat, steps, rollouts = np.clip(found.x, low, high), int(found.nit), int(found.nfev)
    end = flat.reshape(length, dim)
    start_value, end_value = engine.evaluate_controls(belief, np.stack([start, end]))
    nodes += 2 * length
    best, value = (end, end_value) if end_value < start_value else (start.copy(), start_value)
    best.flags.writeable = False
    return Refinement(best, float(value), float(start_value), steps, rollouts, nodes)
