"""``nearest`` against Bailey's own simulator: the measurement streams of
``tests/fixtures/bailey/streams.json`` went through his ``data_associate.m``, ``update.m``
(``KF_cholesky_update.m``) and ``augment.m``, unchanged, in Octave (``driver.m``, the
command in that folder's README); ``bailey.json`` holds his decision for each measurement
and his estimate after each scan. The same streams through the filter's ``nearest`` give
the same decisions and the same estimates to :data:`BAILEY_TOLERANCE`. No Octave needed."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from activeslam import Belief, SlamEKF, get_motion_model, get_sensor_model
from activeslam.association import DROPPED, NEW, AssociationSettings
from activeslam.models import wrap_angle
from tolerances import BAILEY_TOLERANCE

FOLDER = Path(__file__).parent / "fixtures" / "bailey"
STREAMS = json.loads((FOLDER / "streams.json").read_text())
BAILEY = {
    stream["name"]: stream["scans"] for stream in json.loads((FOLDER / "bailey.json").read_text())["streams"]
}
LABELS = {"new": NEW, "dropped": DROPPED}


def relative_difference(actual: np.ndarray, expected: Any) -> float:
    """``max|actual − expected| / max|expected|``."""
    b = np.asarray(expected, dtype=float)
    assert actual.shape == b.shape
    return float(np.max(np.abs(actual - b)) / np.max(np.abs(b)))


def bailey_sensor() -> Any:
    """The range-bearing sensor with the streams' noise: ``R`` as the driver was given it."""
    noise = np.diag(STREAMS["R"])
    sensor = get_sensor_model("range_bearing", noise_std=np.sqrt(noise).tolist())
    assert np.array_equal(sensor.noise_cov, np.asarray(STREAMS["R"]))
    return sensor


def test_every_stream_was_run_through_bailey() -> None:
    assert sorted(BAILEY) == sorted(stream["name"] for stream in STREAMS["streams"])
    decisions = [d for scans in BAILEY.values() for scan in scans for d in scan["decisions"]]
    # every branch of data_associate.m is reached: matches, new landmarks, drops, and two
    # measurements of one scan matched to one landmark (a batch update that stacks it twice)
    assert {"new", "dropped"} <= set(decisions)
    assert any(isinstance(d, int) for d in decisions)
    matched = [
        [d for d in scan["decisions"] if isinstance(d, int)] for scans in BAILEY.values() for scan in scans
    ]
    assert any(len(set(scan)) < len(scan) for scan in matched)


@pytest.mark.parametrize("stream", STREAMS["streams"], ids=lambda s: s["name"])
def test_nearest_makes_baileys_decisions_and_estimates(stream: dict[str, Any]) -> None:
    settings = AssociationSettings("nearest", STREAMS["gate_reject"], STREAMS["gate_augment"])
    motion, sensor = get_motion_model("unicycle"), bailey_sensor()
    mean, cov, ids = np.array(stream["mean"]), np.array(stream["cov"]), ()
    for k, (scan, his) in enumerate(zip(stream["scans"], BAILEY[stream["name"]], strict=True)):
        mean = mean.copy()
        mean[:3] += scan["delta"]  # the driver's stand-in for a prediction
        mean[2] = wrap_angle(mean[2])
        cov = cov.copy()
        cov[:3, :3] += scan["q"]
        ekf = SlamEKF(Belief(mean, cov, ids), motion, sensor)
        z = np.array(scan["z"], dtype=float).reshape(-1, 2)
        decisions = ekf.associate(z, settings)
        assert decisions.tolist() == [LABELS.get(d, d) for d in his["decisions"]], f"scan {k}"
        fresh = len(ids)
        ekf.update_associated(z, decisions, list(range(fresh, fresh + int(np.sum(decisions == NEW)))))
        belief = ekf.belief
        assert relative_difference(belief.mean, his["mean"]) <= BAILEY_TOLERANCE, f"scan {k} mean"
        assert relative_difference(belief.cov, his["cov"]) <= BAILEY_TOLERANCE, f"scan {k} cov"
        mean, cov, ids = np.array(belief.mean), np.array(belief.cov), belief.landmark_ids
    assert math.isfinite(float(np.sum(cov)))
