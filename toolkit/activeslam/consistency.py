"""Filter consistency: normalised estimation error squared (NEES) of the robot pose."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2
from tqdm.auto import tqdm

from .errors import ConfigurationError
from .models import ROBOT_DIM, Array, wrap_angle
from .options import integer
from .planning import Planner
from .scenario import Scenario
from .simulate import Run, simulate


def robot_nees(run: Run) -> Array:
    """``(N+1,)`` ``eᵀ P_rr⁻¹ e`` of the pose error at each step (heading error wrapped).

    A step whose pose covariance is singular (an exact start) gets NaN.

    Parameters
    ----------
    run
        A run whose truth is noisy (else the NEES says nothing).

    Returns
    -------
    Array
        The normalised estimation error squared of the pose, ``k = 0 … N``; χ² with 3
        degrees of freedom for a consistent filter.
    """
    error = run.est_poses - run.true_poses
    error[:, 2] = wrap_angle(error[:, 2])
    nees = np.full(error.shape[0], np.nan)
    for k, (e, cov) in enumerate(zip(error, run.robot_covs, strict=True)):
        if np.linalg.matrix_rank(cov) == ROBOT_DIM:
            nees[k] = float(e @ np.linalg.solve(cov, e))
    return nees


@dataclass(frozen=True)
class NeesSummary:
    """Average NEES over Monte Carlo runs, and the 95 % interval a consistent filter meets."""

    runs: int
    steps: int
    average: Array
    """``(N+1,)`` NEES averaged over runs at each step."""
    interval: tuple[float, float]
    """95 % interval of the run-average of a χ²(3) variable: χ²(3R)/R quantiles."""

    @property
    def time_average(self) -> float:
        """The run-average NEES averaged over the steps ``1 … N``."""
        return float(np.mean(self.average[1:]))

    @property
    def fraction_inside(self) -> float:
        """Share of steps whose run-average NEES lies inside :attr:`interval`."""
        low, high = self.interval
        values = self.average[1:]
        return float(np.mean((values >= low) & (values <= high)))


def nees_study(
    scenario: Scenario, planner: Planner, *, runs: int, steps: int, seed: int = 0, progress: bool = False
) -> NeesSummary:
    """NEES of ``runs`` closed-loop runs with seeds ``seed … seed + runs − 1``.

    Parameters
    ----------
    scenario
        A scenario whose truth is noisy (``truth_noise = true``).
    planner
        The planner of every run.
    runs
        The number of Monte Carlo runs, at least 1.
    steps
        The length of each run.
    seed
        The first seed.
    progress
        Show a progress bar (tqdm) over the runs.

    Returns
    -------
    NeesSummary
        The mean NEES at each step and its 95 % χ² acceptance interval.

    Raises
    ------
    ConfigurationError
        If the scenario's truth is exact, or ``runs`` is not a positive integer.
    """
    if not scenario.truth_noise:
        raise ConfigurationError("a NEES study needs a scenario with truth_noise = true")
    runs = integer("runs", runs, minimum=1)
    seeds = tqdm(range(seed, seed + runs), desc="NEES runs", unit="run", disable=not progress)
    values = np.array([robot_nees(simulate(scenario, planner, steps=steps, seed=s)) for s in seeds])
    low, high = chi2.ppf([0.025, 0.975], df=ROBOT_DIM * runs) / runs
    return NeesSummary(runs, steps, values.mean(axis=0), (float(low), float(high)))
