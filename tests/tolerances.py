"""Named tolerances of the numerical comparisons in the test suite."""

FINITE_DIFFERENCE_STEP = 1e-6
"""Central-difference step for checking Jacobians."""

JACOBIAN_TOLERANCE = 1e-5
"""Absolute agreement of an analytic Jacobian with central differences."""

PSD_TOLERANCE = 1e-10
"""Smallest eigenvalue (relative to the largest) still counted as non-negative."""

EXACT_TOLERANCE = 1e-9
"""Agreement where the mathematics says two quantities are equal."""
