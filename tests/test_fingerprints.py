"""Refactors leave results unchanged: a fixed set of runs matches its committed fingerprints
(``tests/fingerprints.py`` says how the fixture is made): the same controls and landmark
ids exactly, the final mean and covariance to :data:`FINGERPRINT_TOLERANCE` relative, and
the covariance bit for bit."""

from __future__ import annotations

import json

import numpy as np
import pytest

from fingerprints import CASES, FIXTURE, case_key, fingerprint
from tolerances import FINGERPRINT_TOLERANCE

COMMITTED = json.loads(FIXTURE.read_text())


def relative_difference(actual: list, expected: list) -> float:
    """``max|actual − expected| / max|expected|`` (``expected`` all zero: the absolute one)."""
    a, b = np.asarray(actual, dtype=float), np.asarray(expected, dtype=float)
    assert a.shape == b.shape
    scale = float(np.max(np.abs(b), initial=0.0)) or 1.0
    return float(np.max(np.abs(a - b), initial=0.0)) / scale


def test_every_case_is_committed() -> None:
    assert sorted(COMMITTED) == sorted(case_key(*case) for case in CASES)


@pytest.mark.parametrize("case", CASES, ids=[case_key(*case) for case in CASES])
def test_run_matches_its_fingerprint(case: tuple) -> None:
    expected, actual = COMMITTED[case_key(*case)], fingerprint(*case)
    for field in ("controls", "control_indices", "landmark_ids"):
        assert actual[field] == expected[field], field
    for field in ("final_mean", "final_cov"):
        assert relative_difference(actual[field], expected[field]) <= FINGERPRINT_TOLERANCE, field
    assert actual["final_cov_sha256"] == expected["final_cov_sha256"]
