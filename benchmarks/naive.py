"""The yardstick: what a user would write without the engine.

For every sequence in ``U^N``: deep-copy a filterpy ``ExtendedKalmanFilter`` that holds the
belief, step it ``N`` times (predict, then update with zero innovation for the landmarks
visible from the predicted pose), and keep the least ``trace(P)``. Not product code.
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


def naive_search(belief: Belief, problem: PlanningProblem, horizon: int) -> tuple[tuple[int, ...], float]:
    """The least-trace sequence by brute force, ties to the lexicographic first."""
    motion, sensor, controls = problem.motion, problem.sensor, problem.controls
    n = belief.num_states
    landmarks = belief.landmark_means
    template = ExtendedKalmanFilter(dim_x=n, dim_z=2 * landmarks.shape[0])
    template.x = belief.mean.reshape(n, 1).copy()
    template.P = belief.cov.copy()
    best, best_value = None, np.inf
    for sequence in itertools.product(range(controls.shape[0]), repeat=horizon):
        kf = copy.deepcopy(template)
        for index in sequence:
            u = controls[index]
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
        value = float(np.trace(kf.P))
        if best is None or value < best_value - TIE_TOLERANCE * abs(best_value):
            best, best_value = sequence, value
    assert best is not None
    return best, best_value
