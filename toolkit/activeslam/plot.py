"""Figures of runs: paths and 95 % uncertainty ellipses."""

from __future__ import annotations

from pathlib import Path

from matplotlib.axes import Axes
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse as EllipsePatch

from .belief import Ellipse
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


def save_figure(figure: Figure, path: str | Path) -> Path:
    """Write ``figure`` to ``path`` (format from the suffix), creating folders."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(target, dpi=150)
    return target
