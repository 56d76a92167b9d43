"""Named tolerances of the numerical comparisons in the test suite.

Those the conformance kit uses are its own (:mod:`activeslam.testing.numerics`).
"""

__all__ = [
    "BAILEY_TOLERANCE",
    "EXACT_TOLERANCE",
    "FINGERPRINT_TOLERANCE",
    "GIF_PALETTE_SHARE",
    "MONTE_CARLO_SHARE",
]

EXACT_TOLERANCE = 1e-9
"""Agreement where the mathematics says two quantities are equal."""

FINGERPRINT_TOLERANCE = 1e-12
"""Agreement of a fixed run's final mean and covariance with its committed fingerprint,
relative to the largest magnitude of the committed value: what a refactor that reorders
the same arithmetic may change."""

GIF_PALETTE_SHARE = 1e-4
"""The share of a GIF frame's pixels (about 40 of an 80-dpi frame) that may differ from the
same picture drawn directly: the GIF's palette of 256 colours, which depends on the other
frames, may shade a few anti-aliased edge pixels another way."""

BAILEY_TOLERANCE = 1e-9
"""Agreement of ``nearest``'s updated mean and covariance with those Bailey's own
``data_associate.m``, ``KF_cholesky_update.m`` and ``augment.m`` computed on the same
measurement streams (tests/fixtures/bailey), relative to the largest magnitude of his value:
the same update in another form (his Cholesky one, filterpy's Joseph one) and another
language's round-off."""

MONTE_CARLO_SHARE = 0.15
"""Relative agreement of a mean over 1000 Monte Carlo draws of a sum of squares of a
two-dimensional Gaussian with its expectation: at most √2/√1000 ≈ 4.5 % is one standard
error, so 15 % is more than three, with room for the first-order linearisation."""
