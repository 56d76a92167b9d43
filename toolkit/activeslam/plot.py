"""Figures of runs: paths and 95 % uncertainty ellipses."""

from __future__ import annotations

from pathlib import Path

import numpy as np
from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse as EllipsePatch

from .belief import Ellipse
from .models import Array
from .simulate import Run


def _draw_ellipse(ax: Axes, ellipse: Ellipse, **style: object) -> None:
    ax.add_patch(
        EllipsePatch(
            tuple(ellipse.center), ellipse.width, ellipse.height, angle=ellipse.angle_deg, fill=False, **style
        )
    )


def draw_run(ax: Axes, run: Run, *, title: str | None = None, confidence: float = 0.95) -> None:
    """Draw the true and estimated paths, the landmarks and their ellipses on ``ax``."""
    belief = run.final_belief
    ax.plot(run.true_poses[:, 0], run.true_poses[:, 1], "-", color="0.3", lw=1.2, label="true path")
    ax.plot(run.est_poses[:, 0], run.est_poses[:, 1], "--", color="tab:blue", lw=1.0, label="estimated path")
    ax.plot(*run.true_poses[0, :2], "ko", ms=4, label="start")
    ax.plot(run.landmarks[:, 0], run.landmarks[:, 1], "k*", ms=9, label="true landmarks")
    if belief.num_landmarks:
        ax.plot(
            belief.landmark_means[:, 0], belief.landmark_means[:, 1], "r+", ms=8, label="estimated landmarks"
        )
    for ellipse in belief.landmark_ellipses(confidence):
        _draw_ellipse(ax, ellipse, color="tab:red", lw=1.0)
    _draw_ellipse(ax, belief.robot_ellipse(confidence), color="tab:blue", lw=1.0)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(title or f"{run.planner} on {run.scenario}: trace(P)/M = {run.final_trace_per_state:.4g}")
    ax.grid(True, lw=0.3)


def run_figure(run: Run, *, confidence: float = 0.95) -> Figure:
    """A figure of one run, paths and ellipses (``confidence`` of the mass, 95 % default)."""
    figure = Figure(figsize=(6.4, 5.6), layout="constrained")
    ax = figure.add_subplot()
    draw_run(ax, run, confidence=confidence)
    ax.legend(loc="best", fontsize="small")
    return figure


def table1_paths_figure(runs: dict[tuple[str, int], Run], sim_names: dict[int, str]) -> Figure:
    """Fig. 1: paths and 95 % landmark ellipses, one row per scenario, one column per Sim."""
    scenarios = list(dict.fromkeys(scenario for scenario, _ in runs))
    sims = sorted({sim for _, sim in runs})
    figure = Figure(figsize=(4.6 * len(sims), 4.4 * len(scenarios)), layout="constrained")
    axes = figure.subplots(len(scenarios), len(sims), squeeze=False)
    for row, scenario in enumerate(scenarios):
        for column, sim in enumerate(sims):
            run = runs[(scenario, sim)]
            draw_run(
                axes[row][column],
                run,
                title=f"{scenario}, {sim_names[sim]}\ntrace(P)/M = {run.final_trace_per_state:.4g}",
            )
    axes[0][0].legend(loc="best", fontsize="x-small")
    return figure


def trace_band_figure(histories: dict[tuple[str, int], Array], sim_names: dict[int, str]) -> Figure:
    """trace(P)/M against time: mean and 95 % t-interval of the mean over seeds, per Sim."""
    from scipy import stats

    scenarios = list(dict.fromkeys(scenario for scenario, _ in histories))
    figure = Figure(figsize=(6.0 * len(scenarios), 4.2), layout="constrained")
    axes = figure.subplots(1, len(scenarios), squeeze=False)[0]
    for ax, scenario in zip(axes, scenarios, strict=True):
        for sim in sorted(s for name, s in histories if name == scenario):
            values = histories[(scenario, sim)]
            steps = np.arange(values.shape[1])
            mean = values.mean(axis=0)
            half = (
                stats.t.ppf(0.975, values.shape[0] - 1)
                * values.std(axis=0, ddof=1)
                / np.sqrt(values.shape[0])
            )
            ax.plot(steps, mean, label=sim_names[sim])
            ax.fill_between(steps, mean - half, mean + half, alpha=0.25)
        ax.set_yscale("log")
        ax.set_xlabel("step k")
        ax.set_ylabel("trace(P)/M")
        ax.set_title(f"{scenario}: mean and 95 % CI over {values.shape[0]} seeds")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize="small")
    return figure


def save_figure(figure: Figure, path: str | Path) -> Path:
    """Write ``figure`` to ``path`` (format from the suffix), creating folders."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(target, dpi=150)
    return target
