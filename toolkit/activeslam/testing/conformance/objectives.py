"""The objective checks, on batches of covariances of the robot and 0 to 3 landmarks, and
:func:`check_objective`, which runs those that apply.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from typing import Any

import numpy as np
from hypothesis import strategies as st
from hypothesis.database import ExampleDatabase
from hypothesis.extra import numpy as hnp

from ...models import LANDMARK_DIM, ROBOT_DIM, Array
from ...planning import DiagonalObjective
from .. import strategies
from ..numerics import (
    BATCH_TOLERANCE,
    DIAGONAL_WEIGHTS_TOLERANCE,
    MONOTONE_TOLERANCE,
)
from .common import (
    BATCH_SHAPES,
    CheckOutcome,
    ConformanceError,
    Subject,
    _build,
    _Case,
    _close,
    _Draw,
    _draw_options,
    _edge_covariance,
    _fail,
    _register,
    _require_shape,
    _run,
    _run_all,
    _subject,
)

_STATE_SIZES = tuple(ROBOT_DIM + LANDMARK_DIM * m for m in range(4))
"""Sizes of the covariances the objective checks draw: the robot and 0 to 3 landmarks."""

_COVARIANCES = {n: strategies.spd_matrices(n) for n in _STATE_SIZES}
_GAPS = {n: strategies.spd_matrices(n, min_eigenvalue=1e-4, max_eigenvalue=1.0) for n in _STATE_SIZES}

_EDGE_SCALES = (0.5, 1.0, 2.0, 3.0, 5.0, 8.0)
"""Scales of the fixed covariances in the objective checks' edge cases: one per batch element."""


@st.composite
def _cov_batches(draw: st.DrawFn, shapes: st.SearchStrategy[tuple[int, ...]]) -> Array:
    n = draw(st.sampled_from(_STATE_SIZES))
    shape = draw(shapes)
    covs = [draw(_COVARIANCES[n]) for _ in range(int(np.prod(shape)))]
    return np.array(covs).reshape(*shape, n, n)


def _edge_batches(shape: tuple[int, ...]) -> list[_Case]:
    """For each state size, a ``shape`` batch of fixed covariances of different scales."""
    count = int(np.prod(shape))
    return [
        _Case(covs=np.array([_edge_covariance(n, s) for s in _EDGE_SCALES[:count]]).reshape(*shape, n, n))
        for n in _STATE_SIZES
    ]


_SINGLE_BATCHES = st.integers(1, 3).map(lambda b: (b,))
"""Shapes ``(b,)`` of the batches the objective checks draw for one leading axis."""

_EDGE_SINGLE_SHAPE = (3,)


def _run_on_batches(subject: Subject, check: str, prop: Callable[[_Case], object], draw: _Draw) -> None:
    """Run ``prop`` on ``(b, n, n)`` batches: fixed ones of every state size, then drawn ones."""
    cases = st.builds(_Case, covs=_cov_batches(_SINGLE_BATCHES))
    _run(subject, check, cases, prop, draw, _edge_batches(_EDGE_SINGLE_SHAPE))


def _costs(objective: Any, covs: Array) -> Array:
    return np.asarray(objective(covs.copy()), dtype=float)


@_register("objective")
def check_objective_shapes(
    objective: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """Costs of a ``(b, n, n)`` batch of covariances have shape ``(b,)`` and are finite."""
    subject = _subject(objective, "objective")
    function = _build(subject)

    def prop(case: _Case) -> None:
        costs = _require_shape("the costs", _costs(function, case.covs), case.covs.shape[:1])
        if not np.all(np.isfinite(costs)):
            _fail(f"costs {costs.tolist()} of positive-definite covariances are not all finite")

    _run_on_batches(subject, "check_objective_shapes", prop, _Draw(max_examples, seed, database))


@_register("objective")
def check_objective_batch_matches_single(
    objective: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """Costs of a ``(b1, b2, n, n)`` batch equal the costs of each covariance alone."""
    subject = _subject(objective, "objective")
    function = _build(subject)

    def prop(case: _Case) -> None:
        covs = case.covs
        costs = _require_shape("the costs", _costs(function, covs), covs.shape[:2])
        for index in np.ndindex(*covs.shape[:2]):
            alone = _require_shape("the cost of a batch of one", _costs(function, covs[index][None]), (1,))
            if not _close(costs[index], alone[0], BATCH_TOLERANCE):
                _fail(f"cost of batch element {index} is {float(costs[index])!r}, alone {float(alone[0])!r}")

    _run(
        subject,
        "check_objective_batch_matches_single",
        st.builds(_Case, covs=_cov_batches(st.sampled_from(BATCH_SHAPES))),
        prop,
        _Draw(max_examples, seed, database),
        _edge_batches(BATCH_SHAPES[0]),
    )


@st.composite
def _loewner_pairs(draw: st.DrawFn) -> _Case:
    n = draw(st.sampled_from(_STATE_SIZES))
    smaller = draw(_COVARIANCES[n])
    if draw(st.booleans()):
        direction = draw(hnp.arrays(float, n, elements=st.floats(-1.0, 1.0)))
        gap = draw(st.floats(1e-3, 10.0)) * np.outer(direction, direction)
    else:
        gap = draw(_GAPS[n])
    larger = smaller + gap
    return _Case(smaller=smaller, larger=0.5 * (larger + larger.T))


def _loewner_edge_cases() -> list[_Case]:
    """For each state size, a fixed ``A`` and ``A`` plus ``I/2``, plus a gap in the heading's
    variance alone, and in the last state's alone."""
    cases = []
    for n in _STATE_SIZES:
        smaller = _edge_covariance(n, 1.0)
        for gap in (0.5 * np.eye(n), np.diag(np.eye(n)[2]), np.diag(np.eye(n)[-1])):
            cases.append(_Case(smaller=smaller, larger=smaller + gap))
    return cases


@_register("objective")
def check_objective_loewner_monotone(
    objective: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """Monotone under the Loewner order: if ``A ⪯ B`` then ``f(A) ≤ f(B)``."""
    subject = _subject(objective, "objective")
    function = _build(subject)

    def prop(case: _Case) -> None:
        costs = _costs(function, np.stack([case.smaller, case.larger]))
        low, high = float(costs[0]), float(costs[1])
        slack = MONOTONE_TOLERANCE * max(1.0, abs(low), abs(high))
        if not low <= high + slack:
            _fail(f"f(A) = {low!r} > f(B) = {high!r} although A ⪯ B (B − A is positive semi-definite)")

    _run(
        subject,
        "check_objective_loewner_monotone",
        _loewner_pairs(),
        prop,
        _Draw(max_examples, seed, database),
        _loewner_edge_cases(),
    )


def _has_diagonal_weights(subject: Subject) -> bool:
    """Whether the objective has ``diagonal_weights`` (one that cannot be built counts: the
    construction failure is then reported)."""
    try:
        return isinstance(_build(subject), DiagonalObjective)
    except ConformanceError:
        return True


@_register("objective", applies=_has_diagonal_weights, when="has diagonal_weights")
def check_objective_diagonal_weights(
    objective: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """Weights ``w = diagonal_weights(n)`` have shape ``(n,)`` and give ``f(P) = w · diag(P)``.

    For objectives with the optional ``diagonal_weights`` of
    :class:`~activeslam.planning.DiagonalObjective`, which the look-ahead engine uses in
    place of the objective: checked on ``(b, n, n)`` batches of every state size ``n``
    (the robot alone included); a size where it returns ``None`` is not checked.
    """
    subject = _subject(objective, "objective")
    function = _build(subject)

    def prop(case: _Case) -> None:
        covs = case.covs
        n = covs.shape[-1]
        weights = function.diagonal_weights(n)
        if weights is None:
            return
        weights = _require_shape(f"diagonal_weights({n})", weights, (n,)).astype(float)
        if not np.all(np.isfinite(weights)):
            _fail(f"diagonal_weights({n}) = {weights.tolist()} is not finite")
        costs = _require_shape("the costs", _costs(function, covs), covs.shape[:1])
        weighted = np.diagonal(covs, axis1=-2, axis2=-1) @ weights
        if not _close(weighted, costs, DIAGONAL_WEIGHTS_TOLERANCE):
            _fail(
                f"w · diag(P) = {weighted.tolist()} with w = diagonal_weights({n}) = {weights.tolist()}, "
                f"but f(P) = {costs.tolist()}"
            )

    _run_on_batches(subject, "check_objective_diagonal_weights", prop, _Draw(max_examples, seed, database))


def check_objective(
    objective: Any,
    *,
    expected_failed_checks: Mapping[str, str] | None = None,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> list[CheckOutcome]:
    """Run every objective check that applies to ``objective`` (an :class:`ObjectiveSpec`, an
    objective or a plain function of covariances).

    :returns: the outcome of every check; :class:`ConformanceError` lists the failures.
    """
    options = _draw_options(max_examples, seed, database)
    return _run_all(objective, "objective", expected_failed_checks, options)
