"""A run's trajectories as files other tools read: TUM paths and a landmark table.

The estimated and the true path are written in the TUM format (one pose a line,
``timestamp tx ty tz qx qy qz qw``, the heading as a rotation about z), which `evo
<https://github.com/MichaelGrupp/evo>`_ reads for its absolute and relative pose errors
(``evo_ape tum true.tum estimated.tum``); the landmark estimates sit beside their truth
in a CSV table. Numbers are written to 17 significant digits, so a reader gets the run's
floats back exactly.
"""

from __future__ import annotations

import csv
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .belief import Belief
from .errors import ConfigurationError
from .models import Array

if TYPE_CHECKING:
    from .simulate import Run

ESTIMATED_FILE = "estimated.tum"
"""The estimated path's file in a trajectory folder."""
TRUE_FILE = "true.tum"
"""The true path's file."""
LANDMARKS_FILE = "landmarks.csv"
"""The landmark table's file."""
TRAJECTORY_FILES = (ESTIMATED_FILE, TRUE_FILE, LANDMARKS_FILE)
"""Every file :func:`write_trajectories` writes, in the order it writes them."""

TUM_HEADER = "timestamp tx ty tz qx qy qz qw"
"""The TUM format's columns, written as the file's first (comment) line."""
LANDMARK_COLUMNS = ("id", "x_true", "y_true", "mapped", "x", "y", "var_x", "cov_xy", "var_y")
"""The landmark table's columns: the landmark's id (its row in the scenario's
``landmarks.positions``), its true position, whether the final belief holds it and, if it
does, its estimate and the estimate's 2×2 covariance (empty cells for one not mapped)."""
DIGITS = "%.17g"
"""How every number is written: enough digits to read the same float back."""


@dataclass(frozen=True)
class TrajectoryFiles:
    """The files of one run's trajectories."""

    estimated: Path
    true: Path
    landmarks: Path


def checked_sample_time(dt: float) -> float:
    """``dt`` as a float; :class:`ConfigurationError` unless it is a positive finite number."""
    if isinstance(dt, bool) or not isinstance(dt, int | float) or not math.isfinite(dt) or dt <= 0:
        raise ConfigurationError(f"dt must be a positive number of seconds, got {dt!r}")
    return float(dt)


def tum_rows(poses: Array, dt: float) -> Array:
    """``(N+1, 8)`` the TUM rows of ``poses`` (``(N+1, 3)``, ``[x, y, φ]``): the time ``k ·
    dt``, the position with ``z = 0``, and the heading as the unit quaternion ``(0, 0,
    sin φ/2, cos φ/2)``."""
    poses = np.asarray(poses, dtype=float)
    half = poses[:, 2] / 2.0
    zeros = np.zeros(poses.shape[0])
    times = np.arange(poses.shape[0]) * checked_sample_time(dt)
    return np.column_stack([times, poses[:, 0], poses[:, 1], zeros, zeros, zeros, np.sin(half), np.cos(half)])


def write_tum(path: str | Path, poses: Array, dt: float) -> Path:
    """Write ``poses`` (``(N+1, 3)``) to ``path`` in the TUM format (:func:`tum_rows`).

    Returns
    -------
    Path
        ``path``.
    """
    target = Path(path)
    np.savetxt(target, tum_rows(poses, dt), fmt=DIGITS, header=TUM_HEADER)
    return target


def landmark_rows(belief: Belief, truth: Array) -> list[list[str]]:
    """The landmark table (:data:`LANDMARK_COLUMNS`) of ``belief`` against ``truth``
    (``(m, 2)``, by id), one row per landmark of the world in id order."""
    rows = []
    for landmark, position in enumerate(np.asarray(truth, dtype=float)):
        row = [str(landmark), *(DIGITS % v for v in position)]
        if landmark in belief.landmark_ids:
            cov = belief.landmark_cov(landmark)
            estimate = (*belief.landmark_mean(landmark), cov[0, 0], cov[0, 1], cov[1, 1])
            row += ["1", *(DIGITS % v for v in estimate)]
        else:
            row += ["0", *[""] * 5]
        rows.append(row)
    return rows


def write_landmarks(path: str | Path, belief: Belief, truth: Array) -> Path:
    """Write the landmark table of ``belief`` against ``truth`` to ``path`` as CSV with a
    header line (:func:`landmark_rows`).

    Returns
    -------
    Path
        ``path``.
    """
    target = Path(path)
    with target.open("w", newline="", encoding="utf-8") as file:
        writer = csv.writer(file)
        writer.writerow(LANDMARK_COLUMNS)
        writer.writerows(landmark_rows(belief, truth))
    return target


def write_trajectories(run: Run, folder: str | Path, dt: float) -> TrajectoryFiles:
    """Write ``run``'s estimated and true paths (TUM, poses ``k = 0 … N`` at times ``k ·
    dt``) and its final landmark estimates with their truth (CSV) into ``folder``,
    created with its parents where missing (:data:`TRAJECTORY_FILES`).

    Parameters
    ----------
    run
        A closed-loop run.
    folder
        Where the files go; files of those names there are replaced.
    dt
        The time of one step [s] (:func:`~activeslam.models.sample_time_of` the run's
        motion model).

    Returns
    -------
    TrajectoryFiles
        The paths written.

    Raises
    ------
    ConfigurationError
        If ``dt`` is not a positive number (checked before anything is written).
    OSError
        If a file cannot be written.
    """
    dt = checked_sample_time(dt)
    target = Path(folder)
    target.mkdir(parents=True, exist_ok=True)
    return TrajectoryFiles(
        estimated=write_tum(target / ESTIMATED_FILE, run.est_poses, dt),
        true=write_tum(target / TRUE_FILE, run.true_poses, dt),
        landmarks=write_landmarks(target / LANDMARKS_FILE, run.final_belief, run.landmarks),
    )
