"""Named tolerances of the numerical comparisons in the test suite.

Those the conformance kit uses are its own (:mod:`activeslam.testing.numerics`).
"""

__all__ = ["EXACT_TOLERANCE"]

EXACT_TOLERANCE = 1e-9
"""Agreement where the mathematics says two quantities are equal."""
