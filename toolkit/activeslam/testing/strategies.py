"""Hypothesis strategies for activeslam: valid, well-conditioned cases by construction.

Every bound is keyword-only, has a documented default and is checked when the strategy is
built, so a bad bound fails at once (with a :class:`ValueError` naming it) rather than
deep inside a test. Nothing is filtered: landmarks are placed apart from the robot and
from each other, and covariances are built from bounded eigenvalues.

Models are looked up by name through the registry (the built-in ``unicycle`` and
``range_bearing``), never imported.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from hypothesis import strategies as st
from hypothesis.extra import numpy as hnp

from ..belief import Belief
from ..models import LANDMARK_DIM, ROBOT_DIM, Array, wrap_angle
from ..planning import PlanningProblem
from ..registry import Registry, default_registry
from ..scenario import Scenario, scenario_from_tables

__all__ = [
    "beliefs",
    "control_sets",
    "headings",
    "landmark_layouts",
    "planning_problems",
    "poses",
    "scenarios",
    "spd_matrices",
]

TURN_RATE_STEP = 0.01
"""Grid of the turn rates :func:`control_sets` draws, so two controls differ by at least this."""

NEAR_WRAP = 0.01
"""How close to ±π the edge headings of :data:`EDGE_HEADINGS` lie."""

EDGE_HEADINGS = (math.pi, math.pi - NEAR_WRAP, -math.pi + NEAR_WRAP)
"""Headings at the wrap: π itself and :data:`NEAR_WRAP` either side of it, so that any turn
of more than ``NEAR_WRAP`` in the right direction crosses ±π."""


def _check(condition: bool, message: str) -> None:
    if not condition:
        raise ValueError(message)


def _check_number(name: str, value: Any) -> float:
    _check(
        isinstance(value, int | float) and not isinstance(value, bool) and math.isfinite(value),
        f"{name} must be a finite number, got {value!r}",
    )
    return float(value)


def _check_integer(name: str, value: Any) -> int:
    _check(
        isinstance(value, int) and not isinstance(value, bool), f"{name} must be an integer, got {value!r}"
    )
    return int(value)


def _check_choice(name: str, value: Any) -> None:
    _check(value is None or isinstance(value, bool), f"{name} must be True, False or None, got {value!r}")


def _floats(low: float, high: float) -> st.SearchStrategy[float]:
    return st.floats(low, high, allow_nan=False, allow_infinity=False)


def headings() -> st.SearchStrategy[float]:
    """Headings in (−π, π] as :func:`~activeslam.models.wrap_angle` leaves them.

    Half of them are uniform, the other half one of :data:`EDGE_HEADINGS`, at the wrap,
    where a missing ``wrap_angle`` shows (shrinking moves towards the uniform half).
    """
    uniform = st.floats(-math.pi, math.pi).map(lambda angle: float(wrap_angle(angle)))
    return st.one_of(uniform, st.sampled_from(EDGE_HEADINGS))


def poses(*, extent: float = 10.0) -> st.SearchStrategy[Array]:
    """Poses ``[x, y, φ]`` with ``|x|, |y| ≤ extent`` (default 10) and ``φ`` from :func:`headings`."""
    extent = _check_number("extent", extent)
    _check(extent >= 0.0, f"extent must be non-negative, got {extent}")
    return st.tuples(_floats(-extent, extent), _floats(-extent, extent), headings()).map(
        lambda p: np.array(p, dtype=float)
    )


def landmark_layouts(
    *,
    min_landmarks: int = 0,
    max_landmarks: int = 5,
    center: Any = (0.0, 0.0),
    min_distance: float = 1.0,
    max_distance: float = 15.0,
    min_separation: float = 0.5,
) -> st.SearchStrategy[Array]:
    """``(m, 2)`` landmarks at ``min_distance … max_distance`` from ``center``.

    Defaults: 0 to 5 landmarks, 1 m to 15 m from the origin, at least ``min_separation``
    (0.5 m) apart, so none sits on the robot at ``center`` or on another landmark.
    """
    min_landmarks = _check_integer("min_landmarks", min_landmarks)
    max_landmarks = _check_integer("max_landmarks", max_landmarks)
    _check(
        0 <= min_landmarks <= max_landmarks,
        f"need 0 <= min_landmarks <= max_landmarks, got {min_landmarks}, {max_landmarks}",
    )
    min_distance = _check_number("min_distance", min_distance)
    max_distance = _check_number("max_distance", max_distance)
    _check(
        0.0 < min_distance <= max_distance,
        f"need 0 < min_distance <= max_distance, got {min_distance}, {max_distance}",
    )
    min_separation = _check_number("min_separation", min_separation)
    _check(min_separation >= 0.0, f"min_separation must be non-negative, got {min_separation}")
    origin = np.asarray(center, dtype=float)
    _check(
        origin.shape == (2,) and bool(np.all(np.isfinite(origin))),
        f"center must be a finite point [x, y], got {center!r}",
    )
    # Landmarks sit in separate angular sectors, at least half a sector apart in angle and
    # at least min_distance out, which keeps them min_separation apart by construction.
    sector = 2.0 * math.pi / max(max_landmarks, 1)
    _check(
        max_landmarks <= 1 or 2.0 * min_distance * math.sin(0.25 * sector) >= min_separation,
        "min_distance is too small to keep max_landmarks landmarks min_separation apart",
    )

    @st.composite
    def layout(draw: st.DrawFn) -> Array:
        count = draw(st.integers(min_landmarks, max_landmarks))
        sectors = draw(st.permutations(range(max(max_landmarks, 1))))[:count]
        points = []
        for index in sectors:
            angle = sector * (index + draw(_floats(0.25, 0.75)))
            distance = draw(_floats(min_distance, max_distance))
            points.append(origin + distance * np.array([math.cos(angle), math.sin(angle)]))
        return np.array(points, dtype=float).reshape(count, LANDMARK_DIM)

    return layout()


def spd_matrices(
    size: int, *, min_eigenvalue: float = 1e-3, max_eigenvalue: float = 10.0
) -> st.SearchStrategy[Array]:
    """Symmetric positive-definite ``size × size`` matrices with eigenvalues in the bounds.

    Built as ``Q diag(λ) Qᵀ`` with a random rotation ``Q`` and log-uniform ``λ``, so the
    condition number never exceeds ``max_eigenvalue / min_eigenvalue`` (default 10⁻³ to 10,
    so 10⁴).
    """
    size = _check_integer("size", size)
    _check(size >= 1, f"size must be at least 1, got {size}")
    min_eigenvalue = _check_number("min_eigenvalue", min_eigenvalue)
    max_eigenvalue = _check_number("max_eigenvalue", max_eigenvalue)
    _check(
        0.0 < min_eigenvalue <= max_eigenvalue,
        f"need 0 < min_eigenvalue <= max_eigenvalue, got {min_eigenvalue}, {max_eigenvalue}",
    )
    low, high = math.log(min_eigenvalue), math.log(max_eigenvalue)

    @st.composite
    def matrix(draw: st.DrawFn) -> Array:
        logs = draw(hnp.arrays(float, size, elements=_floats(low, high)))
        gauss = draw(hnp.arrays(float, (size, size), elements=_floats(-1.0, 1.0)))
        q, r = np.linalg.qr(gauss + 3.0 * np.eye(size))
        rotation = q * np.sign(np.where(np.diag(r) == 0.0, 1.0, np.diag(r)))
        result = (rotation * np.exp(logs)) @ rotation.T
        return np.asarray(0.5 * (result + result.T))

    return matrix()


def control_sets(
    *,
    min_size: int = 1,
    max_size: int = 5,
    min_speed: float = 0.2,
    max_speed: float = 2.0,
    max_turn_rate: float = 1.0,
) -> st.SearchStrategy[Array]:
    """Control sets ``U`` of ``[v, γ]`` rows: one speed, distinct turn rates.

    Defaults: 1 to 5 controls, speed 0.2 to 2 m/s, turn rates within ±1 rad/s, on a grid
    of :data:`TURN_RATE_STEP` (0.01 rad/s), so no two controls coincide.
    """
    min_size = _check_integer("min_size", min_size)
    max_size = _check_integer("max_size", max_size)
    _check(1 <= min_size <= max_size, f"need 1 <= min_size <= max_size, got {min_size}, {max_size}")
    min_speed = _check_number("min_speed", min_speed)
    max_speed = _check_number("max_speed", max_speed)
    _check(0.0 <= min_speed <= max_speed, f"need 0 <= min_speed <= max_speed, got {min_speed}, {max_speed}")
    max_turn_rate = _check_number("max_turn_rate", max_turn_rate)
    _check(max_turn_rate >= 0.0, f"max_turn_rate must be non-negative, got {max_turn_rate}")
    grid = int(2 * max_turn_rate / TURN_RATE_STEP) + 1
    _check(
        grid >= max_size,
        f"max_turn_rate {max_turn_rate} is too small for {max_size} turn rates {TURN_RATE_STEP} apart",
    )

    @st.composite
    def control_set(draw: st.DrawFn) -> Array:
        speed = draw(_floats(min_speed, max_speed))
        steps = draw(st.lists(st.integers(0, grid - 1), min_size=min_size, max_size=max_size, unique=True))
        turns = [-max_turn_rate + TURN_RATE_STEP * s for s in steps]
        return np.array([[speed, turn] for turn in turns], dtype=float)

    return control_set()


def beliefs(
    *,
    min_landmarks: int = 0,
    max_landmarks: int = 4,
    extent: float = 10.0,
    min_distance: float = 1.0,
    max_distance: float = 15.0,
    min_variance: float = 1e-4,
    max_variance: float = 1.0,
    max_landmark_id: int | None = None,
) -> st.SearchStrategy[Belief]:
    """Beliefs whose landmark means lie ``min_distance … max_distance`` from the pose.

    Defaults: 0 to 4 landmarks, 1 m to 15 m from the estimated pose (itself within
    ±``extent``, 10 m), covariance eigenvalues in ``min_variance … max_variance`` (10⁻⁴ to
    1). Landmark ids are ``0 … m−1`` in slot order when ``max_landmark_id`` is ``None``
    (the default); otherwise distinct ids from ``0 … max_landmark_id`` in any order, for
    testing that nothing confuses ids with slots.
    """
    layouts = landmark_layouts(
        min_landmarks=min_landmarks,
        max_landmarks=max_landmarks,
        min_distance=min_distance,
        max_distance=max_distance,
    )
    pose_strategy = poses(extent=extent)
    covariances = {
        m: spd_matrices(
            ROBOT_DIM + LANDMARK_DIM * m, min_eigenvalue=min_variance, max_eigenvalue=max_variance
        )
        for m in range(min_landmarks, max_landmarks + 1)
    }
    if max_landmark_id is not None:
        max_landmark_id = _check_integer("max_landmark_id", max_landmark_id)
        _check(
            max_landmark_id + 1 >= max_landmarks,
            f"max_landmark_id {max_landmark_id} leaves too few ids for {max_landmarks} landmarks",
        )

    @st.composite
    def belief(draw: st.DrawFn) -> Belief:
        pose = draw(pose_strategy)
        landmarks = pose[:2] + draw(layouts)
        m = landmarks.shape[0]
        cov = draw(covariances[m])
        if max_landmark_id is None:
            ids = tuple(range(m))
        else:
            ids = tuple(draw(st.lists(st.integers(0, max_landmark_id), min_size=m, max_size=m, unique=True)))
        return Belief(np.concatenate([pose, landmarks.ravel()]), cov, ids)

    return belief()


def _motion_table(draw: st.DrawFn) -> dict[str, Any]:
    """Options of the built-in unicycle: ``dt`` 0.2 to 1.5 s, noise std up to 0.2, 0.05."""
    return {
        "model": "unicycle",
        "dt": draw(_floats(0.2, 1.5)),
        "noise_std": [draw(_floats(0.0, 0.2)), draw(_floats(0.0, 0.05))],
    }


def _sensor_table(draw: st.DrawFn, limited_range: bool | None) -> dict[str, Any]:
    """Options of the built-in range-bearing sensor, with a 4 to 10 m range when limited."""
    table: dict[str, Any] = {
        "model": "range_bearing",
        "noise_std": [draw(_floats(0.05, 2.0)), draw(_floats(0.005, 0.1))],
    }
    if draw(st.booleans()) if limited_range is None else limited_range:
        table["max_range"] = draw(_floats(4.0, 10.0))
    return table


def _built(registry: Registry, kind: str, table: dict[str, Any]) -> Any:
    options = dict(table)
    return registry.create(kind, options.pop("model"), **options)


BOX_MARGIN = 0.5
"""Largest reach of a drawn problem's box of controls past its control set, per side."""


def planning_problems(
    *,
    min_controls: int = 1,
    max_controls: int = 3,
    limited_range: bool | None = None,
    registry: Registry | None = None,
) -> st.SearchStrategy[PlanningProblem]:
    """Planning problems with the built-in unicycle and range-bearing models.

    Defaults: 1 to 3 controls from :func:`control_sets`, in a box of controls that reaches
    0 to 0.5 past them on each side (for planners that choose controls inside it); ``dt``
    0.2 to 1.5 s; process noise std up to (0.2, 0.05); sensor noise std (0.05 to 2, 0.005
    to 0.1); a ``max_range`` of 4 to 10 m drawn or not when ``limited_range`` is ``None``
    (the default), always with ``True``, never with ``False``.
    """
    sets = control_sets(min_size=min_controls, max_size=max_controls)
    _check_choice("limited_range", limited_range)

    @st.composite
    def problem(draw: st.DrawFn) -> PlanningProblem:
        chosen = registry or default_registry()
        motion = _built(chosen, "motion_model", _motion_table(draw))
        sensor = _built(chosen, "sensor_model", _sensor_table(draw, limited_range))
        controls = draw(sets)
        margins = draw(hnp.arrays(float, (2, controls.shape[1]), elements=_floats(0.0, BOX_MARGIN)))
        lower, upper = controls.min(axis=0) - margins[0], controls.max(axis=0) + margins[1]
        return PlanningProblem(motion, sensor, controls, lower, upper)

    return problem()


def scenarios(
    *,
    min_landmarks: int = 1,
    max_landmarks: int = 4,
    max_controls: int = 4,
    truth_noise: bool | None = None,
    limited_range: bool | None = False,
    exact_belief: bool = False,
    registry: Registry | None = None,
) -> st.SearchStrategy[Scenario]:
    """Scenarios with the built-in unicycle and range-bearing models.

    Defaults: 1 to 4 landmarks 2 m to 12 m from the start, 1 to 4 controls, 1 to 10 steps,
    unlimited range. ``truth_noise`` and ``limited_range`` (a ``max_range`` of 4 to 10 m
    that hides some landmarks at times) are drawn when ``None``. ``exact_belief`` adds a
    ``[belief]`` whose mean is the truth (pose and every landmark), for tests under
    Assumption III.
    """
    layouts = landmark_layouts(
        min_landmarks=min_landmarks, max_landmarks=max_landmarks, min_distance=2.0, max_distance=12.0
    )
    _check(
        isinstance(max_controls, int) and max_controls >= 1,
        f"max_controls must be at least 1, got {max_controls!r}",
    )
    sets = control_sets(max_size=max_controls)
    _check_choice("truth_noise", truth_noise)
    _check_choice("limited_range", limited_range)
    _check(isinstance(exact_belief, bool), f"exact_belief must be True or False, got {exact_belief!r}")

    @st.composite
    def scenario(draw: st.DrawFn) -> Scenario:
        landmarks = draw(layouts)
        controls = draw(sets)
        sensor = _sensor_table(draw, limited_range)
        noisy = draw(st.booleans()) if truth_noise is None else truth_noise
        tables: dict[str, Any] = {
            "motion": _motion_table(draw),
            "sensor": sensor,
            "robot": {
                "pose": [0.0, 0.0, draw(headings())],
                "pose_std": [draw(_floats(1e-3, 0.1)) for _ in range(3)],
            },
            "landmarks": {"positions": landmarks.tolist()},
            "controls": {"set": controls.tolist()},
            "run": {"steps": draw(st.integers(1, 10)), "truth_noise": noisy},
        }
        if exact_belief:
            n = ROBOT_DIM + LANDMARK_DIM * landmarks.shape[0]
            cov = draw(spd_matrices(n, min_eigenvalue=1e-3, max_eigenvalue=0.5))
            tables["belief"] = {
                "mean": [*tables["robot"]["pose"], *landmarks.ravel().tolist()],
                "cov": cov.tolist(),
            }
        return scenario_from_tables(tables, source="hypothesis scenario", name="drawn", registry=registry)

    return scenario()
