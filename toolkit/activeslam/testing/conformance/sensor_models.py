"""The sensor-model checks, their edge cases (landmarks ahead, abeam and just short of
dead astern, 2 m to 15 m out) and :func:`check_sensor_model`, which runs them.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping
from typing import Any

import numpy as np
from hypothesis import strategies as st
from hypothesis.database import ExampleDatabase
from numpy.typing import NDArray

from ...models import LANDMARK_DIM, ROBOT_DIM, Array
from .. import strategies
from ..numerics import (
    BATCH_TOLERANCE,
    JACOBIAN_TOLERANCE,
    ROUND_TRIP_TOLERANCE,
    numerical_jacobian,
)
from .common import (
    BATCH_SHAPES,
    CheckOutcome,
    Subject,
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

BATCH_SPREAD = 8.0
"""How far behind the first pose of a sensor batch the others may lie, in metres."""


EDGE_LANDMARKS = (
    (2.0, 0.0),
    (4.0, math.pi - strategies.NEAR_WRAP),
    (7.0, 0.5 * math.pi),
    (11.0, -0.5 * math.pi + 0.3),
    (15.0, 0.2),
)
"""Landmarks of the sensor checks' edge cases as (distance, bearing): ahead, just short of
dead astern (where a bearing crosses ±π), abeam; 2 m to 15 m out, so that a range limit
from 2 m to 15 m has landmarks on both sides."""


def _sensor_cases() -> st.SearchStrategy[_Case]:
    """A pose and 1 to 5 landmarks 1 m to 15 m from it."""
    pose_strategy, layouts = strategies.poses(), strategies.landmark_layouts(min_landmarks=1)

    @st.composite
    def cases(draw: st.DrawFn) -> _Case:
        pose = draw(pose_strategy)
        return _Case(pose=pose, landmarks=pose[:2] + draw(layouts))

    return cases()


def _around(pose: Array, distances: Iterable[float], angles: Iterable[float]) -> Array:
    """Landmarks at ``distances`` from ``pose`` in the directions ``pose[2] + angles``."""
    return np.array(
        [
            pose[:2] + distance * np.array([math.cos(pose[2] + angle), math.sin(pose[2] + angle)])
            for distance, angle in zip(distances, angles, strict=True)
        ]
    )


def _sensor_edge_cases() -> list[_Case]:
    """:data:`EDGE_LANDMARKS` seen from each edge pose."""
    distances, bearings = zip(*EDGE_LANDMARKS, strict=True)
    return [_Case(pose=pose, landmarks=_around(pose, distances, bearings)) for pose in _edge_poses()]


def _sensor_run(subject: Subject, check: str, prop: Callable[[_Case], object], draw: _Draw) -> None:
    """Run ``prop`` on the sensor edge cases, then on drawn poses and landmarks."""
    _run(subject, check, _sensor_cases(), prop, draw, _sensor_edge_cases())


@_register("sensor_model")
def check_sensor_noise_cov_symmetric_psd(
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """``noise_cov`` R is a finite, symmetric, positive semi-definite ``obs_dim`` square matrix."""
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)
    _static_check(subject, "check_sensor_noise_cov_symmetric_psd", model, "noise_cov", int(model.obs_dim))


def _per_landmark_jacobian(
    function: Callable[[Array], Array], at: Array, difference: Callable[[Array, Array], Any] | None
) -> Array:
    """``∂ out[i] / ∂ at[i]`` of a per-landmark map ``(m, d) → (m, k)``: shape ``(m, k, d)``."""
    full = numerical_jacobian(function, at, difference=difference)  # (m, k, m, d)
    return np.stack([full[i, :, i, :] for i in range(at.shape[0])]).reshape(at.shape[0], -1, at.shape[1])


@_register("sensor_model")
def check_sensor_jacobians_match_finite_differences(
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """``jacobians`` H_robot and H_landmark equal central differences of ``observe`` (via ``residual``)."""
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)
    k = int(model.obs_dim)

    def prop(case: _Case) -> None:
        pose, landmarks = case.pose, case.landmarks
        m = landmarks.shape[0]
        h_robot, h_landmark = model.jacobians(pose, landmarks)
        _require_shape("H_robot", h_robot, (m, k, ROBOT_DIM))
        _require_shape("H_landmark", h_landmark, (m, k, LANDMARK_DIM))
        numeric_robot = numerical_jacobian(
            lambda p: model.observe(p, landmarks), pose, difference=model.residual
        )
        numeric_landmark = _per_landmark_jacobian(
            lambda points: model.observe(pose, points), landmarks, model.residual
        )
        if not _close(h_robot, numeric_robot, JACOBIAN_TOLERANCE):
            _fail(f"H_robot = {_text(np.asarray(h_robot))}, central differences give {_text(numeric_robot)}")
        if not _close(h_landmark, numeric_landmark, JACOBIAN_TOLERANCE):
            _fail(
                f"H_landmark = {_text(np.asarray(h_landmark))}, "
                f"central differences give {_text(numeric_landmark)}"
            )

    _sensor_run(
        subject, "check_sensor_jacobians_match_finite_differences", prop, _Draw(max_examples, seed, database)
    )


@_register("sensor_model")
def check_inverse_jacobians_match_finite_differences(
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """``inverse_jacobians`` G_robot and G_z equal central differences of ``inverse``."""
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)
    k = int(model.obs_dim)

    def prop(case: _Case) -> None:
        pose = case.pose
        z = np.asarray(model.observe(pose, case.landmarks), dtype=float)
        m = z.shape[0]
        g_robot, g_z = model.inverse_jacobians(pose, z)
        _require_shape("G_robot", g_robot, (m, LANDMARK_DIM, ROBOT_DIM))
        _require_shape("G_z", g_z, (m, LANDMARK_DIM, k))
        numeric_robot = numerical_jacobian(lambda p: model.inverse(p, z), pose)
        numeric_z = _per_landmark_jacobian(lambda zz: model.inverse(pose, zz), z, None)
        if not _close(g_robot, numeric_robot, JACOBIAN_TOLERANCE):
            _fail(f"G_robot = {_text(np.asarray(g_robot))}, central differences give {_text(numeric_robot)}")
        if not _close(g_z, numeric_z, JACOBIAN_TOLERANCE):
            _fail(f"G_z = {_text(np.asarray(g_z))}, central differences give {_text(numeric_z)}")

    _sensor_run(
        subject, "check_inverse_jacobians_match_finite_differences", prop, _Draw(max_examples, seed, database)
    )


@_register("sensor_model")
def check_sensor_batch_matches_single(
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """``observe``, ``jacobians``, ``visible``, ``inverse`` and ``inverse_jacobians`` on a batch
    of poses equal the calls one pose at a time.

    The landmarks lie ahead of the first pose along a direction ``e`` (within ±90° of it),
    1 m to 15 m out, and the other poses up to :data:`BATCH_SPREAD` behind it along ``e``
    with any heading, so every landmark is at least as far from each pose as from the first,
    and a range limit between the near and the far distances sees a landmark from some
    poses of the batch and not from others. Every shape of :data:`BATCH_SHAPES` is drawn.
    """
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)
    k = int(model.obs_dim)

    def batch(
        first: Array, direction: float, ahead: Array, behind: list[float], headings: list[float]
    ) -> _Case:
        """``ahead`` rows are (distance, angle from ``direction``) of the landmarks."""
        e = np.array([math.cos(direction), math.sin(direction)])
        landmarks = _around(np.array([*first[:2], direction]), ahead[:, 0], ahead[:, 1])
        others = [
            np.array([*(first[:2] - t * e), heading]) for t, heading in zip(behind, headings, strict=True)
        ]
        return _Case(poses=np.array([first, *others]), landmarks=landmarks)

    def shaped(case: _Case, shape: tuple[int, int]) -> _Case:
        return _Case(poses=case.poses.reshape(*shape, ROBOT_DIM), landmarks=case.landmarks)

    @st.composite
    def cases(draw: st.DrawFn) -> _Case:
        shape = draw(st.sampled_from(BATCH_SHAPES))
        others = shape[0] * shape[1] - 1
        ahead = np.array(
            [
                [draw(st.floats(1.0, 15.0)), draw(st.floats(-0.5 * math.pi, 0.5 * math.pi))]
                for _ in range(draw(st.integers(1, 5)))
            ]
        )
        return shaped(
            batch(
                draw(strategies.poses()),
                draw(strategies.headings()),
                ahead,
                [draw(st.floats(0.0, BATCH_SPREAD)) for _ in range(others)],
                [draw(strategies.headings()) for _ in range(others)],
            ),
            shape,
        )

    distances = [distance for distance, _ in EDGE_LANDMARKS]
    edge = batch(
        _edge_poses()[1],
        0.0,
        np.array([distances, [0.0, 0.4, -0.8, 1.2, -1.5]]).T,
        [0.5, 1.0, 3.0, 6.0, BATCH_SPREAD],
        [0.0, *strategies.EDGE_HEADINGS, 0.5 * math.pi],
    )

    def prop(case: _Case) -> None:
        poses, landmarks = case.poses, case.landmarks
        shape, m = poses.shape[:-1], landmarks.shape[0]
        z = _require_shape("batched observe", model.observe(poses, landmarks), (*shape, m, k))
        h_robot, h_landmark = model.jacobians(poses, landmarks)
        _require_shape("batched H_robot", h_robot, (*shape, m, k, ROBOT_DIM))
        _require_shape("batched H_landmark", h_landmark, (*shape, m, k, LANDMARK_DIM))
        seen = _require_shape("batched visible", model.visible(poses, landmarks), (*shape, m))
        if seen.dtype != np.bool_:
            _fail(f"visible returned dtype {seen.dtype}, expected bool")
        back = _require_shape("batched inverse", model.inverse(poses, z), (*shape, m, LANDMARK_DIM))
        g_robot, g_z = model.inverse_jacobians(poses, z)
        _require_shape("batched G_robot", g_robot, (*shape, m, LANDMARK_DIM, ROBOT_DIM))
        _require_shape("batched G_z", g_z, (*shape, m, LANDMARK_DIM, k))
        for index in np.ndindex(*shape):
            pose = poses[index]
            pairs = [
                ("observe", z[index], model.observe(pose, landmarks)),
                ("H_robot", np.asarray(h_robot)[index], model.jacobians(pose, landmarks)[0]),
                ("H_landmark", np.asarray(h_landmark)[index], model.jacobians(pose, landmarks)[1]),
                ("inverse", back[index], model.inverse(pose, z[index])),
                ("G_robot", np.asarray(g_robot)[index], model.inverse_jacobians(pose, z[index])[0]),
                ("G_z", np.asarray(g_z)[index], model.inverse_jacobians(pose, z[index])[1]),
            ]
            for what, batched, single in pairs:
                if not _close(batched, single, BATCH_TOLERANCE):
                    _fail(
                        f"{what} of batch element {index} is {_text(np.asarray(batched))}, "
                        f"alone {_text(np.asarray(single))}"
                    )
            alone = np.asarray(model.visible(pose, landmarks))
            if not np.array_equal(seen[index], alone):
                _fail(f"visible of batch element {index} is {seen[index].tolist()}, alone {alone.tolist()}")

    _run(
        subject,
        "check_sensor_batch_matches_single",
        cases(),
        prop,
        _Draw(max_examples, seed, database),
        [shaped(edge, BATCH_SHAPES[0])],
    )


def _round_trip_error(model: Any, pose: Array, landmarks: Array) -> tuple[Array, Array, NDArray[np.bool_]]:
    z = model.observe(pose, landmarks)
    recovered = np.asarray(model.inverse(pose, z), dtype=float)
    _require_shape("inverse(pose, observe(pose, landmarks))", recovered, landmarks.shape)
    scale = np.maximum(1.0, np.linalg.norm(landmarks, axis=-1))
    error = np.linalg.norm(recovered - landmarks, axis=-1) / scale
    seen = _require_shape("visible(pose, landmarks)", model.visible(pose, landmarks), landmarks.shape[:1])
    return recovered, error, np.asarray(seen, dtype=bool)


@_register("sensor_model")
def check_inverse_observation_round_trip(
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """``inverse(pose, observe(pose, L))`` gives back every visible landmark L."""
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)

    def prop(case: _Case) -> None:
        recovered, error, seen = _round_trip_error(model, case.pose, case.landmarks)
        for i in np.flatnonzero(seen & (error > ROUND_TRIP_TOLERANCE)):
            _fail(
                f"visible landmark {case.landmarks[i].tolist()} comes back from its observation as "
                f"{recovered[i].tolist()}"
            )

    _sensor_run(subject, "check_inverse_observation_round_trip", prop, _Draw(max_examples, seed, database))


@_register("sensor_model")
def check_visibility_consistent_with_inverse(
    sensor_model: Any,
    *,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> None:
    """``visible`` agrees on a landmark and on the inverse of its observation.

    A landmark the sensor does not see must not come back from its observation as one it
    does (as a saturating range would make it), and the reverse. Landmarks that come back
    where they were are equal up to round-off, and are not compared.
    """
    subject = _subject(sensor_model, "sensor_model")
    model = _build(subject)

    def prop(case: _Case) -> None:
        pose, landmarks = case.pose, case.landmarks
        recovered, error, seen = _round_trip_error(model, pose, landmarks)
        again = _require_shape("visible(pose, recovered)", model.visible(pose, recovered), seen.shape)
        for i in np.flatnonzero((seen != again.astype(bool)) & (error > ROUND_TRIP_TOLERANCE)):
            state = "visible" if seen[i] else "not visible"
            _fail(
                f"landmark {landmarks[i].tolist()} is {state}, but the inverse of its observation, "
                f"{recovered[i].tolist()}, is {'not ' if again[i] == 0 else ''}visible"
            )

    _sensor_run(
        subject, "check_visibility_consistent_with_inverse", prop, _Draw(max_examples, seed, database)
    )


def check_sensor_model(
    sensor_model: Any,
    *,
    expected_failed_checks: Mapping[str, str] | None = None,
    max_examples: int | None = None,
    seed: int | None = None,
    database: ExampleDatabase | None = None,
) -> list[CheckOutcome]:
    """Run every sensor-model check on ``sensor_model`` (a :class:`SensorModelSpec` or instance).

    :returns: the outcome of every check; :class:`ConformanceError` lists the failures.
    """
    options = _draw_options(max_examples, seed, database)
    return _run_all(sensor_model, "sensor_model", expected_failed_checks, options)
