"""The yardstick: what a user would write without the engine.

For every sequence in ``U^N``: deep-copy a filterpy ``ExtendedKalmanFilter`` that holds the
belief, step it ``N`` times (predict, then update with zero innovation for the landmarks
visible from the predicted pose), and keep the least ``trace(P)``. The same rollout, one
deep copy per evaluation, is the objective of the naive continuous refinement
(``continuous.py``). Not product code.
"""

from __future__ import annotations

import copy
import itertools

import numpy as np
from filterpy.kalman import ExtendedKalmanFilter

from activeslam.belief import Belief
from activeslam.ekf import observation_matrix
from activeslam.lookahead import TIE_TOLERANCE
from activeslam.planning import PlanningProblem


def naive_filter(belief: Belief) -> ExtendedKalmanFilter:
    """A filterpy EKF holding ``belief``: the template every rollout deep-copies."""
    n = belief.num_states
    template = ExtendedKalmanFilter(dim_x=n, dim_z=2 * belief.num_landmarks)
    template.x = belief.mean.reshape(n, 1).copy()
    template.P = belief.cov.copy()
    return template


def naive_rollout(
    template: ExtendedKalmanFilter, belief: Belief, problem: PlanningProblem, controls
) -> float:
    """``trace(P)`` after stepping a deep copy of ``template`` through ``controls``."""
    motion, sensor = problem.motion, problem.sensor
    n = belief.num_states
    landmarks = belief.landmark_means
    kf = copy.deepcopy(template)
    for u in controls:
        pose = kf.x[:3, 0].copy()
        f1, f2 = motion.jacobians(pose, u)
        kf.F = np.eye(n)
        kf.F[:3, :3] = f1
        kf.Q = np.zeros((n, n))
        kf.Q[:3, :3] = f2 @ motion.noise_cov @ f2.T
        kf.predict()
        kf.x[:3, 0] = motion.step(pose, u)
        predicted = kf.x[:3, 0]
        slots = [int(i) for i in np.flatnonzero(sensor.visible(predicted, landmarks))]
        if not slots:
            continue
        h = observation_matrix(sensor, predicted, landmarks[slots], slots, n)
        z = sensor.observe(predicted, landmarks[slots]).reshape(-1, 1)
        noise = np.kron(np.eye(len(slots)), sensor.noise_cov)
        kf.update(z, lambda x, h=h: h, lambda x, z=z: z, R=noise)
    return float(np.trace(kf.P))


def naive_search(belief: Belief, problem: PlanningProblem, horizon: int) -> tuple[tuple[int, ...], float]:
    """The least-trace sequence by brute force, ties to the lexicographic first."""
    controls = problem.controls
    template = naive_filter(belief)
    best, best_value = None, np.inf
    for sequence in itertools.product(range(controls.shape[0]), repeat=horizon):
        value = naive_rollout(template, belief, problem, controls[list(sequence)])
        if best is None or value < best_value - TIE_TOLERANCE * abs(best_value):
            best, best_value = sequence, value
    assert best is not None
    return best, best_value
