"""The motion-model checks, their edge cases (headings at the wrap, corner controls) and
:func:`check_motion_model`, which runs them.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np
from hypothesis import strategies as st
from hypothesis.database import ExampleDatabase
from hypothesis.extra import numpy as hnp

from ...models import ROBOT_DIM, Array
from .. import strategies
from ..numerics import (
    BATCH_TOLERANCE,
    JACOBIAN_TOLERANCE,
    numerical_jacobian,
    wrapped_heading_difference,
)
from .common import (
    BATCH_SHAPES,
    CheckOutcome,
    _build,
    _Case,
    _close,
    _Draw,
    _draw_options,
    _edge_poses,
    _fail,
    _register,
    _require_shape,
    _run,
    _run_all,
    _static_check,
    _subject,
    _text,
)

CONTROL_BOUND = 2.0
"""Each component of the controls the motion checks draw lies within ±this (unless given
``controls``)."""

NOISE_BOUND = 0.3
"""Each component of the noise the motion checks draw lies within ±this."""


def _controls_for(model: Any, controls: st.SearchStrategy[Array] | None) -> st.SearchStrategy[Array]:
    """``controls``, else half corner controls (:func:`_corner_controls`), half uniform in
    ±:data:`CONTROL_BOUND`."""
    if controls is not None:
        return controls
    uniform = hnp.arrays(float, (int(model.control_dim),), elements=st.floats(-CONTROL_BOUND, CONTROL_BOUND))
    return st.one_of(uniform, st.sampled_from(_corner_controls(int(model.control_dim))))


def _corner_controls(dim: int) -> list[Array]:
    """Zero; every component at +bound, and every one at −bound; each component alone at
    ±bound (for the unicycle: standing still, turning on the spot either way, and full
    speed backwards and forwards, straight and turning)."""
    corners = [np.zeros(dim), np.full(dim, CONTROL_BOUND), np.full(dim, -CONTROL_BOUND)]
    for index in range(dim):
        for sign in (1.0, -1.0):
            corner = np.zeros(dim)
            corner[index] = sign * CONTROL_BOUND
            corners.append(corner)
    return corners


def _noise_for(model: Any) -> st.SearchStrategy[Array]:
    return hnp.arrays(float, (int(model.noise_dim),), elements=st.floats(-NOISE_BOUND, NOISE_BOUND))


def _motion_edge_cases(model: Any, controls: st.SearchStrategy[Array] | None) -> list[_Case]:
    """Every edge pose with every corner control (none when ``controls`` is given), and the
    noise at ±:data:`NOISE_BOUND` pushing the heading the way it already points, so that a
    turn crosses ±π."""
    if controls is not None:
        return []
    noise_dim = int(model.noise_dim)
    return [
        _Case(pose=pose, control=control, noise=np.full(noise_dim, math.copysign(NOISE_BOUND, pose[2])))
        for pose in _edge_poses()
        for control in _corner_controls(int(model.control_dim))
    ]


@_register("motion_model")
def check_motion_noise_cov_symmetric_psd(
    motion_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    controls: st.SearchStrategy[Array] | None = None,
) -> None:
    """``noise_cov`` Σ is a finite, symmetric, positive semi-definite ``noise_dim`` square matrix."""
    subject = _subject(motion_model, "motion_model")
    model = _build(subject)
    _static_check(subject, "check_motion_noise_cov_symmetric_psd", model, "noise_cov", int(model.noise_dim))


@_register("motion_model")
def check_motion_step_conventions(
    motion_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    controls: st.SearchStrategy[Array] | None = None,
) -> None:
    """``step`` returns a finite ``[x, y, φ]`` with φ in (−π, π]; ``noise=None`` means zero noise.

    Every pose at the wrap is stepped with every corner control (zero, negative and full
    speeds and turns) before drawn cases, half of which are at the wrap too.
    """
    subject = _subject(motion_model, "motion_model")
    model = _build(subject)

    def prop(case: _Case) -> None:
        moved = _require_shape("step(pose, control)", model.step(case.pose, case.control), (ROBOT_DIM,))
        if not np.all(np.isfinite(moved)):
            _fail(f"step(pose, control) = {moved.tolist()} is not finite")
        if not -math.pi < moved[2] <= math.pi:
            _fail(f"the heading {moved[2]!r} of step(pose, control) is not wrapped to (−π, π]")
        quiet = model.step(case.pose, case.control, np.zeros(int(model.noise_dim)))
        if not _close(quiet, moved, BATCH_TOLERANCE):
            _fail(
                f"step with noise=None gives {moved.tolist()}, with zero noise {np.asarray(quiet).tolist()}"
            )
        noisy = _require_shape(
            "step(pose, control, noise)", model.step(case.pose, case.control, case.noise), (ROBOT_DIM,)
        )
        if not -math.pi < noisy[2] <= math.pi:
            _fail(f"the heading {noisy[2]!r} of step(pose, control, noise) is not wrapped to (−π, π]")

    cases = st.builds(
        _Case, pose=strategies.poses(), control=_controls_for(model, controls), noise=_noise_for(model)
    )
    edge_cases = _motion_edge_cases(model, controls)
    _run(
        subject, "check_motion_step_conventions", cases, prop, _Draw(max_examples, seed, database), edge_cases
    )


@_register("motion_model")
def check_motion_jacobians_match_finite_differences(
    motion_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    controls: st.SearchStrategy[Array] | None = None,
) -> None:
    """``jacobians`` F1 = ∂f/∂pose and F2 = ∂f/∂noise (at zero noise) equal central differences."""
    subject = _subject(motion_model, "motion_model")
    model = _build(subject)
    noise_dim = int(model.noise_dim)

    def prop(case: _Case) -> None:
        pose, control = case.pose, case.control
        f1, f2 = model.jacobians(pose, control)
        _require_shape("F1", f1, (ROBOT_DIM, ROBOT_DIM))
        _require_shape("F2", f2, (ROBOT_DIM, noise_dim))
        numeric_f1 = numerical_jacobian(
            lambda p: model.step(p, control), pose, difference=wrapped_heading_difference
        )
        numeric_f2 = numerical_jacobian(
            lambda d: model.step(pose, control, d), np.zeros(noise_dim), difference=wrapped_heading_difference
        )
        if not _close(f1, numeric_f1, JACOBIAN_TOLERANCE):
            _fail(f"F1 = {_text(np.asarray(f1))}, central differences give {_text(numeric_f1)}")
        if not _close(f2, numeric_f2, JACOBIAN_TOLERANCE):
            _fail(f"F2 = {_text(np.asarray(f2))}, central differences give {_text(numeric_f2)}")

    cases = st.builds(_Case, pose=strategies.poses(), control=_controls_for(model, controls))
    edge_cases = [_Case(pose=case.pose, control=case.control) for case in _motion_edge_cases(model, controls)]
    _run(
        subject,
        "check_motion_jacobians_match_finite_differences",
        cases,
        prop,
        _Draw(max_examples, seed, database),
        edge_cases,
    )


@_register("motion_model")
def check_motion_batch_matches_single(
    motion_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    controls: st.SearchStrategy[Array] | None = None,
) -> None:
    """``step`` and ``jacobians`` on a ``(b1, b2)`` batch equal the calls one pose at a time.

    Every shape of :data:`BATCH_SHAPES` is drawn; the edge pose and corner control cases
    run first as one ``(b, 1)`` batch (when ``controls`` is not given).
    """
    subject = _subject(motion_model, "motion_model")
    model = _build(subject)
    noise_dim, control_dim = int(model.noise_dim), int(model.control_dim)

    pose_strategy, control_strategy = strategies.poses(), _controls_for(model, controls)
    noise_strategy = _noise_for(model)

    def batch(shape: tuple[int, ...], poses: list[Array], controls: list[Array], noise: list[Array]) -> _Case:
        return _Case(
            poses=np.array(poses).reshape(*shape, ROBOT_DIM),
            controls=np.array(controls).reshape(*shape, control_dim),
            noise=np.array(noise).reshape(*shape, noise_dim),
        )

    @st.composite
    def cases(draw: st.DrawFn) -> _Case:
        shape = draw(st.sampled_from(BATCH_SHAPES))
        count = shape[0] * shape[1]
        return batch(
            shape,
            [draw(pose_strategy) for _ in range(count)],
            [draw(control_strategy) for _ in range(count)],
            [draw(noise_strategy) for _ in range(count)],
        )

    def prop(case: _Case) -> None:
        shape = case.poses.shape[:-1]
        moved = _require_shape(
            "batched step", model.step(case.poses, case.controls, case.noise), (*shape, ROBOT_DIM)
        )
        f1, f2 = model.jacobians(case.poses, case.controls)
        _require_shape("batched F1", f1, (*shape, ROBOT_DIM, ROBOT_DIM))
        _require_shape("batched F2", f2, (*shape, ROBOT_DIM, noise_dim))
        for index in np.ndindex(*shape):
            pose, control, noise = case.poses[index], case.controls[index], case.noise[index]
            single = model.step(pose, control, noise)
            if not _close(moved[index], single, BATCH_TOLERANCE):
                _fail(
                    f"step of batch element {index} is {moved[index].tolist()}, "
                    f"alone {np.asarray(single).tolist()}"
                )
            one_f1, one_f2 = model.jacobians(pose, control)
            if not _close(np.asarray(f1)[index], one_f1, BATCH_TOLERANCE):
                _fail(f"F1 of batch element {index} differs from the single call")
            if not _close(np.asarray(f2)[index], one_f2, BATCH_TOLERANCE):
                _fail(f"F2 of batch element {index} differs from the single call")

    singles = _motion_edge_cases(model, controls)
    edge_cases = (
        [
            batch(
                (len(singles), 1),
                [case.pose for case in singles],
                [case.control for case in singles],
                [case.noise for case in singles],
            )
        ]
        if singles
        else []
    )
    _run(
        subject,
        "check_motion_batch_matches_single",
        cases(),
        prop,
        _Draw(max_examples, seed, database),
        edge_cases,
    )


def check_motion_model(
    motion_model: Any,
    *,
    expected_failed_checks: Mapping[str, str] | None = None,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
    controls: st.SearchStrategy[Array] | None = None,
) -> list[CheckOutcome]:
    """Run every motion-model check on ``motion_model`` (a :class:`MotionModelSpec` or instance).

    :param controls: a strategy of single controls ``(control_dim,)`` (default: each
        component uniform in ±2, half of them corners such as zero or negative speed, and
        fixed edge cases).
    :returns: the outcome of every check; :class:`ConformanceError` lists the failures.
    """
    options = {**_draw_options(max_examples, seed, database), "controls": controls}
    return _run_all(motion_model, "motion_model", expected_failed_checks, options)
