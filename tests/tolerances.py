"""Named tolerances of the numerical comparisons in the test suite.

Those the conformance kit also uses are its own (:mod:`activeslam.testing.numerics`).
"""

from activeslam.testing.numerics import FINITE_DIFFERENCE_STEP, JACOBIAN_TOLERANCE, PSD_TOLERANCE

__all__ = ["EXACT_TOLERANCE", "FINITE_DIFFERENCE_STEP", "JACOBIAN_TOLERANCE", "PSD_TOLERANCE"]

EXACT_TOLERANCE = 1e-9
"""Agreement where the mathematics says two quantities are equal."""
