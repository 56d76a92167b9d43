"""Fingerprints of a fixed set of closed-loop runs, to hold refactors to "outputs unchanged".

Each case is a scenario, a planner with options, a seed and a run length, chosen to cover
every built-in planner on known worlds (``paper-3``, ``paper-7``, a box of controls) and on
discovering worlds (``world-35``, ``random-20m``, ``grid-100``, ``em-40``). A fingerprint keeps the
controls applied (values and rows of ``U``), the final landmark ids, mean and whole
covariance (JSON floats, which read back exactly), and the SHA-256 of the final
covariance's bytes (bit for bit).

Regenerate the committed file only on purpose, when a change of results is intended and
explained, with ``python tests/fingerprints.py`` from the project's root.
"""

from __future__ import annotations

import hashlib
import json
from pathlib import Path
from typing import Any

import numpy as np

import activeslam as slam

FIXTURE = Path(__file__).parent / "fixtures" / "fingerprints.json"

CASES: tuple[tuple[str, str, dict[str, Any], int, int], ...] = (
    ("paper-3", "circular", {"index": 2}, 0, 20),
    ("paper-3", "greedy", {}, 0, 20),
    ("paper-3", "greedy", {}, 1, 20),
    ("paper-3", "nstep", {}, 0, 6),
    ("paper-3", "mpc", {}, 0, 6),
    ("paper-3", "hybrid", {"horizon": 3}, 0, 20),
    ("paper-3", "receding", {"horizon": 2}, 1, 12),
    ("paper-3", "adaptive", {"keep_plan": True}, 0, 20),
    ("paper-3", "adaptive", {"predictor": "margin", "threshold": 0.1}, 1, 20),
    ("paper-7", "greedy", {"objective": "logdet"}, 0, 20),
    ("paper-7", "hybrid", {"horizon": 2}, 1, 15),
    ("paper-7", "adaptive", {}, 0, 15),
    ("paper-3-box", "continuous", {"horizon": 2}, 0, 8),
    ("world-35", "explore", {}, 0, 40),
    ("world-35", "lawnmower", {}, 0, 60),
    ("world-35", "waypoints", {"waypoints": [[20.0, 0.0], [20.0, 20.0], [0.0, 20.0]]}, 1, 40),
    ("world-35", "hybrid", {"horizon": 2}, 0, 30),
    ("random-20m", "explore", {"horizon": 2}, 1, 30),
    ("random-20m", "lawnmower", {}, 0, 40),
    ("grid-100", "lawnmower", {}, 0, 40),
    ("grid-100", "greedy", {}, 1, 30),
    ("world-35", "active", {}, 0, 150),
    ("world-35", "active", {}, 1, 150),
    ("em-40", "active", {}, 0, 150),
)


def case_key(scenario: str, planner: str, options: dict[str, Any], seed: int, steps: int) -> str:
    """The case's name in the fixture."""
    return f"{scenario} {planner} {json.dumps(options, sort_keys=True)} seed={seed} steps={steps}"


def fingerprint(
    scenario: str, planner: str, options: dict[str, Any], seed: int, steps: int
) -> dict[str, Any]:
    """The run's fingerprint: controls, final landmark ids, mean, covariance and its hash."""
    options = dict(options)
    objective = options.pop("objective", None)
    built = (
        slam.get_planner(planner, objective=slam.get_objective(objective), **options)
        if objective
        else slam.get_planner(planner, **options)
    )
    run = slam.simulate(slam.load_scenario(scenario), built, steps=steps, seed=seed)
    belief = run.final_belief
    cov = np.ascontiguousarray(belief.cov, dtype=np.float64)
    return {
        "controls": run.controls.tolist(),
        "control_indices": run.control_indices.tolist(),
        "landmark_ids": [int(i) for i in belief.landmark_ids],
        "final_mean": belief.mean.tolist(),
        "final_cov": cov.tolist(),
        "final_cov_sha256": hashlib.sha256(cov.tobytes()).hexdigest(),
    }


def main() -> None:
    """Write the fixture from the code as it is."""
    table = {case_key(*case): fingerprint(*case) for case in CASES}
    FIXTURE.write_text(json.dumps(table, indent=1) + "\n")
    print(f"wrote {len(table)} fingerprints to {FIXTURE}")


if __name__ == "__main__":
    main()
