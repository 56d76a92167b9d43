"""What association costs: one step's association and update beside the known-association
update, on a map of 100 landmarks.

    python benchmarks/association.py [--landmarks 100] [--repeats 200] [--clutter 3] [--json FILE]

The belief holds ``--landmarks`` landmarks on a grid, 4 m apart, with a correlated
covariance (a random factor plus a diagonal: every landmark correlated with the robot and
with every other, as after a loop); the robot stands in the middle with the range-bearing
sensor of ``world-35`` (20 m, 180°, σ = 0.1 m and 1°). One step's measurements are those of
the landmarks in view with noise, in a shuffled order, plus ``--clutter`` false alarms.

Cases, each on a fresh filter of the same belief (building it is not timed):

- ``known``: :meth:`SlamEKF.update_checked` with the landmarks' ids (the known-association
  update; false alarms left out, as ``known`` drops them);
- ``nearest``, ``jcbb``: :meth:`SlamEKF.associate` and :meth:`SlamEKF.update_associated`
  with every measurement; their association alone is reported beside.

The median of ``--repeats`` times per case (CPU time of this process, BLAS on one thread)
and the ratio to ``known``; the goal is a ratio of at most 3. Printed as a table, and as
JSON with ``--json``.
"""

from __future__ import annotations

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import math
import statistics
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from activeslam import Belief, SlamEKF, get_motion_model, get_sensor_model
from activeslam.association import NEW, AssociationSettings
from activeslam.cli import BoundedFlag
from activeslam.options import Option

GOAL = 3.0
"""The most one step's association and update may cost, as a multiple of the known-association update."""


def belief_and_scan(landmarks: int, clutter: int, seed: int = 0) -> tuple[Belief, Any, Any, Any, Any]:
    """The belief, the sensor, and one step's measurements: ``(belief, sensor, ids, z_known,
    z_all)`` with ``ids``/``z_known`` the landmarks in view and ``z_all`` those with the
    false alarms, shuffled."""
    rng = np.random.default_rng(seed)
    side = math.ceil(math.sqrt(landmarks))
    grid = np.stack(np.meshgrid(np.arange(side), np.arange(side)), axis=-1).reshape(-1, 2)[:landmarks] * 4.0
    truth = grid + rng.uniform(-1.0, 1.0, grid.shape)
    pose = np.array([*(grid.mean(axis=0) + 0.5), 0.4])
    n = 3 + 2 * landmarks
    factor = rng.standard_normal((n, n)) * 0.02 / math.sqrt(n)
    cov = factor @ factor.T + np.diag(np.r_[0.05, 0.05, 0.002, np.full(2 * landmarks, 0.04)])
    mean = np.r_[pose, truth.ravel()] + rng.multivariate_normal(np.zeros(n), cov)
    sensor = get_sensor_model(
        "range_bearing",
        noise_std=[0.1, 0.0175],
        max_range=20.0,
        field_of_view=math.pi,
        clutter_rate=float(clutter),
    )
    ids = np.flatnonzero(sensor.visible(pose, truth))
    noise = rng.standard_normal((ids.shape[0], 2)) * [0.1, 0.0175]
    z_known = sensor.observe(pose, truth[ids]) + noise
    z_all = np.concatenate([z_known, sensor.false_alarms(rng, clutter)])
    z_all = z_all[rng.permutation(z_all.shape[0])]
    return Belief(mean, cov, tuple(range(landmarks))), sensor, ids.tolist(), z_known, z_all


def cpu_median(operation: Callable[[SlamEKF], object], fresh: Callable[[], SlamEKF], repeats: int) -> float:
    """Median CPU seconds of ``operation`` on a fresh filter (made outside the timing)."""
    times = []
    for _ in range(repeats):
        ekf = fresh()
        started = time.process_time()
        operation(ekf)
        times.append(time.process_time() - started)
    return statistics.median(times)


def measure(landmarks: int, repeats: int, clutter: int) -> dict[str, Any]:
    """Every case's median time and ratio to ``known``."""
    belief, sensor, ids, z_known, z_all = belief_and_scan(landmarks, clutter)
    motion = get_motion_model("unicycle")

    def fresh() -> SlamEKF:
        return SlamEKF(belief, motion, sensor)

    cases: dict[str, float] = {
        "known": cpu_median(lambda ekf: ekf.update_checked(ids, z_known), fresh, repeats)
    }
    for method in ("nearest", "jcbb"):
        settings = AssociationSettings(method)

        def step(ekf: SlamEKF, settings: AssociationSettings = settings) -> None:
            decisions = ekf.associate(z_all, settings)
            new = int(np.sum(decisions == NEW))
            ekf.update_associated(z_all, decisions, list(range(landmarks, landmarks + new)))

        cases[method] = cpu_median(step, fresh, repeats)
        cases[f"{method} association alone"] = cpu_median(
            lambda ekf, s=settings: ekf.associate(z_all, s), fresh, repeats
        )
    known = cases["known"]
    return {
        "landmarks": landmarks,
        "in_view": len(ids),
        "false_alarms": clutter,
        "repeats": repeats,
        "goal_ratio": GOAL,
        "cases": {
            name: {"median_ms": 1e3 * seconds, "ratio_to_known": seconds / known}
            for name, seconds in cases.items()
        },
    }


LANDMARKS = Option("integer", None, "Landmarks of the map.", minimum=1, maximum=2000, name="landmarks")
"""``--landmarks``: a dense covariance of 2000 landmarks is 128 MB, copied for every case."""
REPEATS = Option("integer", None, "Times per case.", minimum=1, maximum=100_000, name="repeats")
FALSE_ALARMS = Option("integer", None, "False alarms.", minimum=0, maximum=1000, name="clutter")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument(
        "--landmarks", type=BoundedFlag("--landmarks", LANDMARKS), default=100, help=LANDMARKS.describe()
    )
    parser.add_argument(
        "--repeats", type=BoundedFlag("--repeats", REPEATS), default=200, help=REPEATS.describe()
    )
    parser.add_argument(
        "--clutter",
        type=BoundedFlag("--clutter", FALSE_ALARMS),
        default=3,
        help=f"false alarms in the step; {FALSE_ALARMS.describe()}",
    )
    parser.add_argument("--json", type=Path, help="write the results as JSON to this file")
    args = parser.parse_args()
    result = measure(args.landmarks, args.repeats, args.clutter)
    print(
        f"{result['landmarks']} landmarks, {result['in_view']} in view, "
        f"{result['false_alarms']} false alarms, median of {result['repeats']}"
    )
    print(f"{'case':28} {'ms':>8} {'× known':>8}")
    for name, case in result["cases"].items():
        print(f"{name:28} {case['median_ms']:8.3f} {case['ratio_to_known']:8.2f}")
    if args.json:
        args.json.write_text(json.dumps(result, indent=2) + "\n", encoding="utf-8")


if __name__ == "__main__":
    main()
