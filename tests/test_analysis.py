"""§III.A: the information bounds come from null spaces, and finite observation approaches them."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from activeslam import get_sensor_model
from activeslam.analysis import (
    PAPER_EXAMPLE,
    InformationLimit,
    finite_moved_min_eigenvalue,
    moved_limit,
    observation_information,
    pose_block_noise,
    stationary_limit,
)
from activeslam.cli import main
from activeslam.testing.strategies import landmark_layouts, poses, spd_matrices

LIMIT_TOLERANCE = 1e-4
"""Relative gap allowed between the limit and 10⁸ finite observations."""

SENSOR = get_sensor_model("range_bearing", noise_std=np.sqrt(PAPER_EXAMPLE["observation_cov"]).tolist())
PRIOR = np.diag(PAPER_EXAMPLE["prior"])
BEACON = np.array([PAPER_EXAMPLE["beacon"]])
FIRST = observation_information(SENSOR, np.array(PAPER_EXAMPLE["first_pose"]), BEACON)
SECOND = observation_information(SENSOR, np.array(PAPER_EXAMPLE["second_pose"]), BEACON)


def test_info_example_prints_the_papers_four_numbers(capsys):
    assert main(["info-example", "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    assert round(result["stationary"], 4) == 2.9038
    assert round(result["moved"]["0"], 4) == 50.5
    assert round(result["moved"]["0.2"], 4) == 3.4986
    assert round(result["moved"]["0.5"], 4) == 1.9605


def test_info_example_table_for_people(capsys):
    assert main(["info-example"]) == 0
    assert "2.9038" in capsys.readouterr().out


@pytest.mark.parametrize("observations", [10**6, 10**8])
def test_stationary_limit_matches_many_observations(observations):
    limit = stationary_limit(PRIOR, FIRST)
    finite = np.linalg.eigvalsh(PRIOR + observations * FIRST)[0]
    assert finite <= limit * (1 + 1e-12)
    assert finite == pytest.approx(
        limit, rel=100 * LIMIT_TOLERANCE if observations < 10**8 else LIMIT_TOLERANCE
    )


@pytest.mark.parametrize("variance", PAPER_EXAMPLE["process_noise"])
def test_moved_limit_matches_many_observations(variance):
    noise = pose_block_noise(5, variance)
    limit = moved_limit(PRIOR, FIRST, SECOND, noise)
    if variance == 0:
        finite = np.linalg.eigvalsh(PRIOR + 10**8 * (FIRST + SECOND))[0]
    else:
        finite = finite_moved_min_eigenvalue(PRIOR, FIRST, SECOND, noise, 10**8)
    assert finite == pytest.approx(limit, rel=LIMIT_TOLERANCE)


def test_moving_beats_staying_only_when_process_noise_is_small():
    stay = stationary_limit(PRIOR, FIRST)
    assert moved_limit(PRIOR, FIRST, SECOND, pose_block_noise(5, 0.2)) > stay
    assert moved_limit(PRIOR, FIRST, SECOND, pose_block_noise(5, 0.5)) < stay


@settings(max_examples=30)
@given(pose=poses(extent=5.0), data=st.data(), observations=st.integers(1, 1000))
def test_finite_observation_never_exceeds_the_limit(pose, data, observations):
    landmarks = data.draw(landmark_layouts(min_landmarks=1, max_landmarks=2, center=pose[:2]))
    n = 3 + 2 * landmarks.shape[0]
    prior = data.draw(spd_matrices(n, min_eigenvalue=0.1, max_eigenvalue=100.0))
    gain = observation_information(SENSOR, pose, landmarks)
    assert np.linalg.matrix_rank(gain) <= 2 * landmarks.shape[0]
    limit = stationary_limit(prior, gain)
    assert np.linalg.eigvalsh(prior + observations * gain)[0] <= limit * (1 + 1e-9)


def test_an_information_limit_with_nothing_finite_left():
    full = InformationLimit.of(np.eye(2)).observe_forever(np.eye(2))
    assert full.min_eigenvalue() == float("inf")
    np.testing.assert_array_equal(full.covariance(), np.zeros((2, 2)))
