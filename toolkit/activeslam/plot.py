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


def _panels(count: int, width: float, height: float) -> tuple[Figure, list[Axes]]:
    columns = min(count, 3)
    rows = -(-count // columns)
    figure = Figure(figsize=(width * columns, height * rows), layout="constrained")
    axes = list(figure.subplots(rows, columns, squeeze=False).flat)
    for ax in axes[count:]:
        ax.set_visible(False)
    return figure, axes[:count]


def trace_band_figure(histories: dict[tuple[str, str], Array]) -> Figure:
    """trace(P)/M against time, one panel per first key and one curve per second key:
    mean and 95 % t-interval of the mean over the rows (seeds) of each ``(seeds, steps + 1)``
    array (no band for one seed)."""
    from scipy import stats

    panels = list(dict.fromkeys(panel for panel, _ in histories))
    figure, axes = _panels(len(panels), 6.0, 4.2)
    for ax, panel in zip(axes, panels, strict=True):
        for (name, label), values in histories.items():
            if name != panel:
                continue
            steps = np.arange(values.shape[1])
            mean = values.mean(axis=0)
            ax.plot(steps, mean, label=label)
            if values.shape[0] > 1:
                half = (
                    stats.t.ppf(0.975, values.shape[0] - 1)
                    * values.std(axis=0, ddof=1)
                    / np.sqrt(values.shape[0])
                )
                ax.fill_between(steps, mean - half, mean + half, alpha=0.25)
        seeds = sorted({v.shape[0] for (name, _), v in histories.items() if name == panel})
        ax.set_yscale("log")
        ax.set_xlabel("step k")
        ax.set_ylabel("trace(P)/M")
        band = f"mean and 95 % CI over {'/'.join(map(str, seeds))} seeds"
        ax.set_title(f"{panel}: {band}" if len(panel) <= 16 else f"{panel}\n{band}", fontsize="medium")
        ax.grid(True, which="both", lw=0.3)
        ax.legend(fontsize="small")
    return figure


def distribution_figure(values: dict[tuple[str, str], list[float]], metric: str) -> Figure:
    """The final ``metric`` per planner: a box and every run as a dot, one panel per first
    key, one box per second key."""
    panels = list(dict.fromkeys(panel for panel, _ in values))
    figure, axes = _panels(len(panels), 5.0, 4.0)
    jitter = np.random.default_rng(0)
    for ax, panel in zip(axes, panels, strict=True):
        labels = [label for name, label in values if name == panel]
        data = [np.asarray(values[(panel, label)], dtype=float) for label in labels]
        data = [d[np.isfinite(d)] for d in data]
        ax.boxplot(data, showfliers=False)
        for position, d in enumerate(data, start=1):
            ax.plot(position + jitter.uniform(-0.12, 0.12, d.size), d, ".", color="tab:blue", alpha=0.5, ms=4)
        ax.set_xticks(range(1, len(labels) + 1), labels, rotation=20, ha="right", fontsize="small")
        ax.set_ylabel(metric)
        ax.set_title(panel, fontsize="medium")
        ax.grid(True, axis="y", lw=0.3)
    return figure


def save_figure(figure: Figure, path: str | Path) -> Path:
    """Write ``figure`` to ``path`` (format from the suffix), creating folders."""
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(target, dpi=150)
    return target
