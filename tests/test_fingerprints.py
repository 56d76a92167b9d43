"""Refactors leave results unchanged: a fixed set of runs matches its committed fingerprints
bit for bit (``tests/fingerprints.py`` says how the fixture is made)."""

from __future__ import annotations

import json

import pytest

from fingerprints import CASES, FIXTURE, case_key, fingerprint

COMMITTED = json.loads(FIXTURE.read_text())


def test_every_case_is_committed() -> None:
    assert sorted(COMMITTED) == sorted(case_key(*case) for case in CASES)


@pytest.mark.parametrize("case", CASES, ids=[case_key(*case) for case in CASES])
def test_run_matches_its_fingerprint(case: tuple) -> None:
    expected, actual = COMMITTED[case_key(*case)], fingerprint(*case)
    for field in ("controls", "control_indices", "landmark_ids", "final_mean", "final_cov_diagonal"):
        assert actual[field] == expected[field], field
    assert actual["final_cov_sha256"] == expected["final_cov_sha256"]
