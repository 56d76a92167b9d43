"""Belief: validation, block views and 95 % ellipses."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given

from activeslam import Belief
from activeslam.belief import confidence_ellipse
from activeslam.testing.strategies import spd_matrices
from tolerances import EXACT_TOLERANCE


def test_blocks_and_slots():
    cov = np.diag(np.arange(1.0, 8.0))
    belief = Belief(np.arange(7.0), cov, (4, 2))
    np.testing.assert_array_equal(belief.robot_mean, [0.0, 1.0, 2.0])
    np.testing.assert_array_equal(belief.landmark_mean(2), [5.0, 6.0])
    np.testing.assert_array_equal(belief.landmark_cov(4), np.diag([4.0, 5.0]))
    assert belief.slot(2) == 1
    assert belief.num_states == 7
    with pytest.raises(KeyError, match="landmark 3 is not in the belief"):
        belief.landmark_mean(3)


def test_beliefs_are_immutable_copies():
    mean = np.zeros(3)
    belief = Belief(mean, np.eye(3))
    mean[0] = 5.0
    assert belief.mean[0] == 0.0
    with pytest.raises(ValueError, match="read-only"):
        belief.cov[0, 0] = 2.0


@pytest.mark.parametrize(
    ("mean", "cov", "ids", "message"),
    [
        (np.zeros(4), np.eye(4), (), "mean must have shape"),
        (np.zeros(5), np.eye(4), (0,), "cov must have shape"),
        (np.zeros(5), np.eye(5) + np.triu(np.ones((5, 5)), 1), (0,), "symmetric"),
        (np.full(3, np.nan), np.eye(3), (), "finite"),
        (np.zeros(7), np.eye(7), (1, 1), "unique"),
        (np.zeros(5), np.eye(5), ("a",), "integers"),
        (np.zeros(3), -np.eye(3), (), "positive semi-definite; smallest eigenvalue -1"),
    ],
)
def test_invalid_beliefs_are_rejected(mean, cov, ids, message):
    with pytest.raises(ValueError, match=message):
        Belief(mean, cov, ids)


@given(cov=spd_matrices(2))
def test_ellipse_axes_hold_95_percent(cov):
    """The ellipse boundary is the Mahalanobis radius √χ²₂(0.95) = √5.991."""
    ellipse = confidence_ellipse([1.0, 2.0], cov, 0.95)
    angle = np.radians(ellipse.angle_deg)
    major = np.array([np.cos(angle), np.sin(angle)]) * ellipse.width / 2
    minor = np.array([-np.sin(angle), np.cos(angle)]) * ellipse.height / 2
    for axis in (major, minor):
        distance = axis @ np.linalg.solve(cov, axis)
        assert distance == pytest.approx(5.991464547107979, rel=1e-6)
    assert ellipse.width >= ellipse.height - EXACT_TOLERANCE
