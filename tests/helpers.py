"""Small helpers shared by the tests."""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from tolerances import FINITE_DIFFERENCE_STEP, PSD_TOLERANCE


def numerical_jacobian(function: Callable[[np.ndarray], np.ndarray], at: np.ndarray) -> np.ndarray:
    """Central differences of ``function`` at ``at``: shape ``output.shape + at.shape``."""
    at = np.asarray(at, dtype=float)
    base = np.asarray(function(at))
    result = np.empty(base.shape + at.shape)
    for index in np.ndindex(at.shape):
        step = np.zeros_like(at)
        step[index] = FINITE_DIFFERENCE_STEP
        difference = np.asarray(function(at + step)) - np.asarray(function(at - step))
        result[(..., *index)] = difference / (2.0 * FINITE_DIFFERENCE_STEP)
    return result


def is_psd(matrix: np.ndarray) -> bool:
    """Whether a symmetric matrix is positive semi-definite up to round-off."""
    eigenvalues = np.linalg.eigvalsh(0.5 * (matrix + matrix.T))
    scale = max(float(np.max(np.abs(eigenvalues))), 1.0)
    return bool(eigenvalues[0] >= -PSD_TOLERANCE * scale)
