"""The tolerances of "symmetric" and "positive semi-definite", defined once.

Beliefs, scenario files and the conformance kit (:mod:`activeslam.testing.numerics`
re-exports these) all judge covariances by the same two tests.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike

SYMMETRY_TOLERANCE = 1e-9
"""Largest ``|A − Aᵀ|`` relative to ``max(1, max|A|)`` counted as symmetric."""

PSD_TOLERANCE = 1e-10
"""Smallest eigenvalue (relative to the largest, or to 1 if that is smaller) still counted
as non-negative."""


def is_symmetric(matrix: ArrayLike, *, tolerance: float = SYMMETRY_TOLERANCE) -> bool:
    """Whether a square matrix equals its transpose up to ``tolerance`` (relative)."""
    a = np.asarray(matrix, dtype=float)
    if a.ndim != 2 or a.shape[0] != a.shape[1]:
        return False
    scale = max(float(np.max(np.abs(a), initial=0.0)), 1.0)
    return bool(np.max(np.abs(a - a.T), initial=0.0) <= tolerance * scale)


def smallest_eigenvalue(matrix: ArrayLike) -> float:
    """The smallest eigenvalue of the symmetric part of a square matrix (``inf`` if empty)."""
    a = np.asarray(matrix, dtype=float)
    eigenvalues = np.linalg.eigvalsh(0.5 * (a + a.T))
    return float(eigenvalues[0]) if eigenvalues.size else float("inf")


def is_psd(matrix: ArrayLike, *, tolerance: float = PSD_TOLERANCE) -> bool:
    """Whether the symmetric part of a matrix is positive semi-definite up to round-off."""
    a = np.asarray(matrix, dtype=float)
    eigenvalues = np.linalg.eigvalsh(0.5 * (a + a.T))
    scale = max(float(np.max(np.abs(eigenvalues), initial=0.0)), 1.0)
    return bool(eigenvalues.size == 0 or eigenvalues[0] >= -tolerance * scale)
