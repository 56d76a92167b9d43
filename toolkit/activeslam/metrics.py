"""Whole-world metrics of a run: how much of the world was mapped, how well, at what cost.

``trace(P)`` and ``trace(P)/M`` count only the states in the belief, so a robot that maps
fewer landmarks looks better on them. :func:`world_uncertainty` counts every landmark of
the world instead, an unmapped one at a stated prior variance per coordinate, so runs
that mapped different numbers of landmarks compare on one scale. :func:`world_error` is
its counterpart scored against the truth: the squared errors the filter actually made
where ``world_uncertainty`` has the variances it believes it made, equal to them in
expectation when the filter is consistent (and larger when it is overconfident).
"""

from __future__ import annotations

import math

import numpy as np
from scipy.stats import chi2

from .belief import Belief
from .models import LANDMARK_DIM, ROBOT_DIM, Array, IntArray, MotionModel, SensorModel

DEFAULT_PRIOR_STD = 10.0
"""Default ``[world] prior_std`` [m]: the standard deviation per coordinate at which
:func:`world_uncertainty` counts a landmark the belief does not hold."""
MAX_PRIOR_STD = 1e6
"""Largest ``prior_std`` [m] (a coordinate's magnitude bound)."""


COUNTS = ("mapped", "landmarks", "steps_to_90")
"""The whole-world metrics that are counts: landmarks mapped at the end, and in the world;
the steps until 90 % of them were mapped (``None`` if never)."""
MEASURES = (
    "map_rmse",
    "robot_rmse",
    "landmark_nees",
    "path_length",
    "final_world_uncertainty",
    "world_error",
    "distance_to_90",
)
"""The whole-world metrics that are real numbers (``None`` where not finite, e.g. the
map RMSE of a run that mapped nothing, or where never reached: ``distance_to_90``)."""
METRICS = COUNTS + MEASURES
"""Every whole-world metric by the name ``simulate --json``, the store and
:class:`~activeslam.runs.RunSummary` give it."""


def true_slots(belief: Belief, landmarks: int) -> list[int] | None:
    """The slots of ``belief``'s landmarks that are landmarks of the world (ids below
    ``landmarks``), or ``None`` when all are: a map made with an association other than
    ``known`` may hold spurious landmarks (a false alarm's, or a second copy of one), whose
    ids are ``landmarks`` and up. The metrics score the true ones and leave the spurious
    ones out (a run counts them apart, :attr:`Run.spurious <activeslam.simulate.Run.spurious>`)."""
    ids = belief.landmark_ids
    if not ids or max(ids) < landmarks:
        return None
    return [slot for slot, i in enumerate(ids) if i < landmarks]


def mapped_count(belief: Belief, landmarks: int) -> int:
    """How many of the world's ``landmarks`` ``belief`` holds (spurious ones not counted)."""
    slots = true_slots(belief, landmarks)
    return len(belief.landmark_ids) if slots is None else len(slots)


def true_belief(belief: Belief, landmarks: int) -> Belief:
    """``belief`` without its spurious landmarks (:func:`true_slots`): their rows and
    columns taken out, the marginal of the robot and the true landmarks; ``belief`` itself
    when it has none."""
    slots = true_slots(belief, landmarks)
    if slots is None:
        return belief
    states = np.r_[
        np.arange(ROBOT_DIM),
        (
            ROBOT_DIM
            + LANDMARK_DIM * np.repeat(slots, LANDMARK_DIM)
            + np.tile(np.arange(LANDMARK_DIM), len(slots))
        ),
    ].astype(np.intp)
    ids = tuple(belief.landmark_ids[slot] for slot in slots)
    return Belief(belief.mean[states], belief.cov[np.ix_(states, states)], ids)


def world_uncertainty(belief: Belief, landmarks: int, prior_std: float) -> float:
    """``trace(P)`` plus ``2 · prior_std²`` for each of the world's ``landmarks`` that
    ``belief`` has not mapped: the trace over the robot and every landmark of the world
    (a spurious landmark's variance is no part of it, :func:`true_belief`)."""
    belief = true_belief(belief, landmarks)
    unmapped = landmarks - len(belief.landmark_ids)
    return belief.trace + LANDMARK_DIM * prior_std**2 * unmapped


def world_error(belief: Belief, truth: Array, prior_std: float) -> float:
    """The squared position error ``‖m̂ᵢ − mᵢ‖²`` of every mapped landmark, plus ``2 ·
    prior_std²`` for each landmark of ``truth`` (``(m, 2)``, indexed by id) that ``belief``
    has not mapped [m²]: the truth's counterpart of :func:`world_uncertainty` over the
    landmarks, equal in expectation to its landmark part for a consistent filter."""
    errors = landmark_errors(true_belief(belief, truth.shape[0]), truth)
    unmapped = truth.shape[0] - errors.shape[0]
    return float((errors**2).sum()) + LANDMARK_DIM * prior_std**2 * unmapped


def anchor_floor(
    motion: MotionModel, sensor: SensorModel, controls: Array, pose: Array, truth: Array
) -> float:
    """A floor [m²] under the mean :func:`world_error` of the mapped landmarks of any run
    that starts exactly at ``pose`` among the landmarks ``truth`` (``(m, 2)``), whatever it
    plans: the Cramér–Rao bound, to first order, of an oracle told the whole map and path
    relative to each other, the least over the first control (a row of ``controls``).

    Only the world frame is then left to estimate, and only the data that touch the exact
    start pose carry it: the landmarks seen from it and the first motion's noise ``d``
    (``x₁ = f(pose, u₀, d)``). The map moves with ``x₁``: ``∂mᵢ/∂d = Lᵢ F₂`` with
    ``Lᵢ = [I₂, ⊥(mᵢ − p₁)]``; the information on ``d`` is ``Σ⁻¹ + Σⱼ (Hⱼ Lⱼ F₂)ᵀ R⁻¹ (Hⱼ Lⱼ
    F₂)`` over the landmarks seen at the start (``Hⱼ = ∂h/∂m``), and the floor is
    ``Σᵢ tr(Lᵢ F₂ J⁻¹ F₂ᵀ Lᵢᵀ)`` over every landmark. A real filter knows less, so no
    consistent one ends below it; a final ``world_uncertainty`` below it is overconfidence.
    """
    pose, truth = np.asarray(pose, dtype=float), np.asarray(truth, dtype=float)
    seen = np.flatnonzero(np.asarray(sensor.visible(pose, truth), dtype=bool))
    _, h_landmark = sensor.jacobians(pose, truth[seen])
    noise_information = np.linalg.inv(motion.noise_cov)
    floors = []
    for control in np.asarray(controls, dtype=float):
        first = motion.step(pose, control)
        _, f_noise = motion.jacobians(pose, control)
        lever = np.zeros((truth.shape[0], LANDMARK_DIM, ROBOT_DIM))
        lever[:, 0, 0] = lever[:, 1, 1] = 1.0
        lever[:, 0, 2], lever[:, 1, 2] = first[1] - truth[:, 1], truth[:, 0] - first[0]
        moves = lever @ f_noise
        observed = h_landmark @ moves[seen]
        information = noise_information + np.einsum(
            "sji,jk,skl->il", observed, np.linalg.inv(sensor.noise_cov), observed
        )
        floors.append(float(np.einsum("mij,jk,mik->", moves, np.linalg.inv(information), moves)))
    return min(floors)


MAPPED_SHARE = 0.9
"""The share of the world's landmarks at which :func:`steps_to_90` and :func:`distance_to_90`
count the world as mapped."""


def steps_to_90(mapped_per_step: IntArray, landmarks: int) -> int | None:
    """The first step ``k`` at which at least 90 % (:data:`MAPPED_SHARE`) of the world's
    ``landmarks`` are in the belief, from ``mapped_per_step`` (``(N+1,)``, ``k = 0 … N``);
    ``None`` if that never happens."""
    reached = np.flatnonzero(np.asarray(mapped_per_step) >= MAPPED_SHARE * landmarks)
    return int(reached[0]) if reached.size else None


def travelled(poses: Array) -> Array:
    """``(N+1,)`` the distance [m] along the polyline through the positions of ``poses``
    from the first to each: 0 at ``k = 0``, :func:`path_length` (up to rounding) at the end."""
    steps = np.hypot(*np.diff(poses[:, :2], axis=0).T)
    return np.concatenate([[0.0], np.cumsum(steps)])


def distance_to_90(mapped_per_step: IntArray, poses: Array, landmarks: int) -> float | None:
    """The distance [m] travelled along ``poses`` (``(N+1, 3)``, the true path) by the step
    :func:`steps_to_90` gives; ``None`` if 90 % of the landmarks are never mapped."""
    step = steps_to_90(mapped_per_step, landmarks)
    return None if step is None else float(travelled(poses)[step])


def landmark_errors(belief: Belief, truth: Array) -> Array:
    """``(n, 2)`` estimate minus truth of each mapped landmark, in slot order
    (``truth`` is ``(m, 2)``, indexed by landmark id)."""
    return belief.landmark_means - truth[list(belief.landmark_ids)]


def map_rmse(belief: Belief, truth: Array) -> float:
    """``sqrt(mean ‖m̂ᵢ − mᵢ‖²)`` over the mapped landmarks of the world [m] (spurious ones
    left out, :func:`true_belief`); NaN when none is mapped."""
    errors = landmark_errors(true_belief(belief, truth.shape[0]), truth)
    if errors.shape[0] == 0:
        return math.nan
    return float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))


def landmark_nees(belief: Belief, truth: Array) -> float:
    """``eᵀ P_LL⁻¹ e`` of the stacked errors ``e`` of the mapped landmarks with their joint
    covariance ``P_LL``: χ² with ``2·n`` degrees of freedom for a consistent filter. NaN
    when none is mapped or ``P_LL`` is singular. Spurious landmarks are left out: the
    NEES is that of the marginal of the true ones (:func:`true_belief`)."""
    belief = true_belief(belief, truth.shape[0])
    errors = landmark_errors(belief, truth).ravel()
    if errors.size == 0:
        return math.nan
    cov = belief.cov[ROBOT_DIM:, ROBOT_DIM:]
    if np.linalg.matrix_rank(cov) < errors.size:
        return math.nan
    return float(errors @ np.linalg.solve(cov, errors))


def nees_interval(dof: int, probability: float = 0.99) -> tuple[float, float]:
    """The two-sided interval that a χ² variable with ``dof`` degrees of freedom falls in
    with ``probability``: where a consistent filter's NEES lies but for ``1 − probability``
    of its runs (below it the filter is too cautious, above it overconfident)."""
    low, high = chi2.ppf([(1 - probability) / 2, (1 + probability) / 2], df=dof)
    return float(low), float(high)


def robot_rmse(est_poses: Array, true_poses: Array) -> float:
    """``sqrt(mean_k ‖p̂_k − p_k‖²)`` of the position (x, y) over every step ``k = 0 … N`` [m]."""
    errors = est_poses[:, :2] - true_poses[:, :2]
    return float(np.sqrt(np.mean(np.sum(errors**2, axis=1))))


def path_length(poses: Array) -> float:
    """Length of the polyline through the positions (x, y) of ``poses`` [m]."""
    return float(np.sum(np.linalg.norm(np.diff(poses[:, :2], axis=0), axis=1)))
