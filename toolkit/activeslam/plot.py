"""Figures of runs and studies: paths with 95 % uncertainty ellipses (one run, Fig. 1, and
an animation of a run), trace(P)/M and the mapped fraction over time with 95 % bands, and
the spread of a final metric per planner."""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.artist import Artist
from matplotlib.axes import Axes
from matplotlib.colors import to_rgba
from matplotlib.figure import Figure
from matplotlib.patches import Ellipse as EllipsePatch
from matplotlib.patches import Rectangle, Wedge
from matplotlib.ticker import MaxNLocator, PercentFormatter
from numpy.typing import NDArray

from .belief import Belief, Ellipse
from .errors import ConfigurationError
from .models import Array, SensorModel, field_of_view_of, max_range_of
from .options import ANIMATION_DPI, ANIMATION_FPS
from .registry import Registry, default_registry
from .runs import OWN_METRIC
from .scenario import RUN_STEPS
from .simulate import Run

TRUTH_COLOR = "black"
ROBOT_COLOR = "tab:orange"
LANDMARK_COLOR = "tab:purple"
SPURIOUS_COLOR = "tab:gray"
"""Landmarks of the map that are none of the world's (:attr:`~activeslam.simulate.Run.spurious`)."""
SENSOR_COLOR = "tab:green"


def metric_label(name: str, registry: Registry | None = None) -> str:
    """How figures name a metric or objective.

    Parameters
    ----------
    name
        A registered objective's name, or ``OWN_METRIC`` (each run's own objective).
    registry
        Where the objective is registered (default: the default registry).

    Returns
    -------
    str
        The objective's registered ``label`` (``trace_per_state`` → "trace(P)/M"; the
        ``landmark_`` variants name the landmark block ``P_L`` of size ``M_L``);
        ``OWN_METRIC`` → "each run's own objective"; an objective without a label, or
        not registered, by its name.
    """
    if name == OWN_METRIC:
        return "each run's own objective"
    spec = (registry or default_registry()).components("objective").get(name)
    label = getattr(spec.spec, "label", "") if spec is not None else ""
    return label or name


def _draw_ellipse(ax: Axes, ellipse: Ellipse, color: str) -> None:
    """``ellipse``'s outline, above the markers (a final ellipse of a short run is a few
    decimetres across: the size of a marker, which would hide it)."""
    ax.add_patch(
        EllipsePatch(
            tuple(ellipse.center),
            ellipse.width,
            ellipse.height,
            angle=ellipse.angle_deg,
            fill=False,
            edgecolor=color,
            lw=1.3,
            zorder=ELLIPSE_ZORDER,
        )
    )


ELLIPSE_ZORDER = 3
"""Ellipses are drawn above the lines and markers of a run (matplotlib's default 2)."""


def _legend_marker(ax: Axes, label: str, **style: Any) -> None:
    """An entry of the legend that draws nothing on ``ax`` (for patches too small to show)."""
    ax.plot([], [], linestyle="none", label=label, **style)


def _draw_footprint(ax: Axes, sensor: SensorModel, pose: Array, reach: float) -> None:
    """The region ``sensor`` sees from ``pose``: its ``max_range`` and ``field_of_view``
    (the optional capabilities :class:`~activeslam.models.RangeLimitedSensor` and
    :class:`~activeslam.models.FieldOfViewSensor`), out to ``reach`` when the range is
    unlimited; nothing when it has neither."""
    max_range, field_of_view = max_range_of(sensor), field_of_view_of(sensor)
    if max_range is None and field_of_view is None:
        return
    half_angle = 180.0 if field_of_view is None else min(math.degrees(field_of_view) / 2, 180.0)
    heading = math.degrees(float(pose[2]))
    parts = [
        "unlimited range" if max_range is None else f"range {max_range:g} m",
        *([] if field_of_view is None else [f"field of view {2 * half_angle:.0f}°"]),
    ]
    ax.add_patch(
        Wedge(
            (float(pose[0]), float(pose[1])),
            reach if max_range is None else max_range,
            heading - half_angle,
            heading + half_angle,
            facecolor=to_rgba(SENSOR_COLOR, 0.1),
            edgecolor=SENSOR_COLOR,
            lw=0.8,
            label=f"sensor at the end: {', '.join(parts)}",
        )
    )


def draw_run(
    ax: Axes,
    run: Run,
    *,
    sensor: SensorModel | None = None,
    title: str | None = None,
    confidence: float = 0.95,
    bounds: Array | None = None,
) -> None:
    """Draw one run on ``ax``: the true path (solid black) and the estimated path (dashed
    orange) with their start and end, the true and estimated landmarks (spurious ones, made
    of a false alarm or a copy, apart), the final ellipses of
    the robot and the landmarks, the sensor's footprint at the final true pose and, if
    given, the world's bounds.

    Parameters
    ----------
    ax
        The axes to draw on; every artist has a legend label, the ellipses through an
        entry of their own (``ax`` gets no legend: callers place it).
    run
        The run.
    sensor
        The run's sensor; its range and field of view
        (:func:`~activeslam.models.max_range_of`, :func:`~activeslam.models.field_of_view_of`)
        are drawn when it has either.
    title
        The axes' title; by default planner, scenario, seed, steps and final trace(P)/M.
    confidence
        The probability mass inside each ellipse.
    bounds
        ``[[x_min, y_min], [x_max, y_max]]`` of the world (a scenario's ``bounds``), drawn
        as a dotted rectangle.
    """
    belief = run.final_belief
    if bounds is not None:
        (x_min, y_min), (x_max, y_max) = np.asarray(bounds, dtype=float)
        ax.add_patch(
            Rectangle(
                (x_min, y_min), x_max - x_min, y_max - y_min, fill=False, ls=":", lw=0.9,
                edgecolor=TRUTH_COLOR, label="world bounds",
            )
        )  # fmt: skip
    percent = f"{100 * confidence:g} %"
    ax.plot(*run.true_poses[:, :2].T, "-", color=TRUTH_COLOR, lw=1.3, label="true path")
    ax.plot(*run.est_poses[:, :2].T, "--", color=ROBOT_COLOR, lw=1.3, dashes=(4, 2), label="estimated path")
    ax.plot(*run.true_poses[0, :2], "o", color=TRUTH_COLOR, ms=6, label="start")
    ax.plot(*run.true_poses[-1, :2], "s", color=TRUTH_COLOR, ms=6, label="true end")
    ax.plot(*run.est_poses[-1, :2], "s", mfc="none", mec=ROBOT_COLOR, mew=1.5, ms=8, label="estimated end")
    _draw_ellipse(ax, belief.robot_ellipse(confidence), ROBOT_COLOR)
    _legend_marker(ax, f"{percent} ellipse of the robot", marker="o", mfc="none", mec=ROBOT_COLOR, ms=11)
    ax.plot(
        *run.landmarks.T,
        "*",
        mfc="none",
        mec=TRUTH_COLOR,
        mew=0.9,
        ms=9,
        label="true landmarks",
    )
    if belief.num_landmarks:
        # a landmark of the map that is none of the world's (a false alarm's, a copy) is told apart
        spurious = np.asarray(belief.landmark_ids) >= run.num_landmarks
        means = belief.landmark_means
        if not spurious.all():
            ax.plot(
                *means[~spurious].T, "+", color=LANDMARK_COLOR, mew=1.5, ms=8, label="estimated landmarks"
            )
        if spurious.any():
            ax.plot(*means[spurious].T, "x", color=SPURIOUS_COLOR, mew=1.0, ms=6, label="spurious landmarks")
        for ellipse, apart in zip(belief.landmark_ellipses(confidence), spurious, strict=True):
            _draw_ellipse(ax, ellipse, SPURIOUS_COLOR if apart else LANDMARK_COLOR)
        _legend_marker(
            ax,
            f"{percent} ellipses of the landmarks",
            marker="o",
            mfc="none",
            mec=LANDMARK_COLOR,
            ms=11,
        )
    if sensor is not None:
        final = run.true_poses[-1]
        points = np.vstack([run.true_poses[:, :2], run.est_poses[:, :2], run.landmarks])
        _draw_footprint(ax, sensor, final, float(np.max(np.hypot(*(points - final[:2]).T))))
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title(
        title
        or f"{run.planner} on {run.scenario}, seed {run.seed}, {len(run.controls)} steps\n"
        f"trace(P)/M = {run.final_trace_per_state:.4g} at the end",
        fontsize="medium",
    )
    ax.grid(True, lw=0.3)


def _legend_entries(axes: Iterable[Axes]) -> tuple[list[Artist], list[str]]:
    """The labelled artists of ``axes``, each label once, in drawing order."""
    entries: dict[str, Artist] = {}
    for ax in axes:
        handles, labels = ax.get_legend_handles_labels()
        for handle, label in zip(handles, labels, strict=True):
            entries.setdefault(label, handle)
    return list(entries.values()), list(entries)


def run_figure(
    run: Run,
    *,
    sensor: SensorModel | None = None,
    confidence: float = 0.95,
    title: str | None = None,
    bounds: Array | None = None,
) -> Figure:
    """The figure of one run (``activeslam simulate --plot``): :func:`draw_run` with its
    legend beside the map.

    Parameters
    ----------
    run
        The run.
    sensor
        The run's sensor, for its footprint (see :func:`draw_run`); ``None`` draws none.
    confidence
        The probability mass inside each ellipse.
    title
        The axes' title; by default scenario, planner, seed, steps and final trace(P)/M.
    bounds
        The world's bounds, drawn as a dotted rectangle (see :func:`draw_run`).

    Returns
    -------
    Figure
        One axes.
    """
    figure = Figure(figsize=(8.6, 5.6), layout="constrained")
    ax = figure.add_subplot()
    draw_run(ax, run, sensor=sensor, confidence=confidence, title=title, bounds=bounds)
    figure.legend(*_legend_entries([ax]), loc="outside right upper", fontsize="small")
    return figure


def run_until(run: Run, k: int, belief: Belief) -> Run:
    """The first ``k`` steps of ``run``, ending with ``belief`` (the belief at step ``k``).

    Parameters
    ----------
    run
        A run of ``N`` steps.
    k
        The last step kept, ``0 … N``.
    belief
        The belief at step ``k``, as :func:`~activeslam.simulate.simulate` shows it to
        its observers (:class:`~activeslam.observers.OnStep`).

    Returns
    -------
    Run
        The run as it stood at step ``k``: what :func:`draw_run` draws as one frame of
        :func:`animate`.

    Raises
    ------
    ConfigurationError
        If ``k`` is not a step of ``run``.
    """
    steps = len(run.controls)
    if not 0 <= k <= steps:
        raise ConfigurationError(f"step {k} is not a step of a run of {steps} steps")
    return replace(
        run,
        controls=run.controls[:k],
        control_indices=run.control_indices[:k],
        series={
            name: values[: k + 1 if len(values) == steps + 1 else k] for name, values in run.series.items()
        },
        planning_seconds=run.planning_seconds[:k],
        final_belief=belief,
    )


ANIMATION_WRITERS = {".gif": "pillow", ".mp4": "ffmpeg"}
"""The file types :func:`animate` writes, with the matplotlib writer of each."""


def check_animation_settings(path: str | Path, *, fps: int = 8, dpi: float = 80.0, every: int = 1) -> str:
    """The matplotlib writer of an animation to ``path``, once its settings are checked: what
    :func:`animate` checks first, and ``activeslam animate`` before its run.

    Parameters
    ----------
    path, fps, dpi, every
        As :func:`animate` takes them.

    Returns
    -------
    str
        ``pillow`` for a ``.gif``, ``ffmpeg`` for an ``.mp4``.

    Raises
    ------
    ConfigurationError
        If ``path`` is neither ``.gif`` nor ``.mp4``, ``.mp4`` is asked for without
        ``ffmpeg``, or ``fps``, ``dpi`` or ``every`` is out of range.
    """
    from matplotlib.animation import writers

    target = Path(path)
    writer = ANIMATION_WRITERS.get(target.suffix.lower())
    if writer is None:
        raise ConfigurationError(f"{target}: an animation is written as .gif or .mp4, not {target.suffix!r}")
    if not writers.is_available(writer):
        raise ConfigurationError(
            f"{target}: writing {target.suffix} needs {writer} on the PATH; write a .gif"
        )
    ANIMATION_FPS.check(fps)
    RUN_STEPS.check(every, "every")
    ANIMATION_DPI.check(dpi)
    return writer


def animation_title(run: Run, k: int, label: str, value: float, steps: int | None = None) -> str:
    """The title of frame ``k`` of :func:`animate`: the run, its step of ``steps`` (default:
    the run's length; a run under way gives the length it will have), and the objective."""
    return (
        f"{run.planner} on {run.scenario}, seed {run.seed}, "
        f"step {k} of {len(run.controls) if steps is None else steps}\n{label} = {value:.4g}"
    )


def animation_frames(
    run: Run,
    beliefs: Sequence[Belief],
    *,
    sensor: SensorModel | None = None,
    objective: str | None = None,
    registry: Registry | None = None,
    confidence: float = 0.95,
    bounds: Array | None = None,
    dpi: float = 80.0,
) -> tuple[Figure, Callable[[int], None]]:
    """The figure of :func:`animate` and what draws its frame of step ``k`` on it.

    The view is fixed: the limits of the last frame (:func:`run_figure` of the whole run,
    the world's ``bounds`` included), so the map does not move while the paths grow.

    Parameters
    ----------
    run, beliefs, sensor, objective, registry, confidence, bounds, dpi
        As :func:`animate` takes them (the view is settled at the frames' ``dpi``, which
        the layout depends on).

    Returns
    -------
    tuple
        The figure, drawn as its last frame, and ``draw(k)``, which draws the frame of
        step ``k`` (``0 … N``) in its place.
    """
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    steps = len(run.controls)
    if len(beliefs) != steps + 1:
        raise ConfigurationError(f"a run of {steps} steps has {steps + 1} beliefs, got {len(beliefs)}")
    cost = (registry or default_registry()).objective(objective)
    label = metric_label(cost.name, registry)

    def frame(k: int) -> tuple[Run, str]:
        return run_until(run, k, beliefs[k]), animation_title(run, k, label, float(cost(beliefs[k].cov)))

    last, last_title = frame(steps)
    figure = run_figure(last, sensor=sensor, confidence=confidence, title=last_title, bounds=bounds)
    FigureCanvasAgg(figure)
    figure.set_dpi(dpi)
    figure.draw_without_rendering()  # the layout and the equal aspect settle the view
    (ax,) = figure.axes
    view = ax.get_xlim(), ax.get_ylim()

    def draw(k: int) -> None:
        ax.clear()
        shown, title = frame(k)
        draw_run(ax, shown, sensor=sensor, confidence=confidence, title=title, bounds=bounds)
        ax.set_aspect("auto")  # the view is the last frame's, equal already for this box
        ax.set_xlim(view[0])
        ax.set_ylim(view[1])

    return figure, draw


def animate(
    run: Run,
    beliefs: Sequence[Belief],
    path: str | Path,
    *,
    sensor: SensorModel | None = None,
    objective: str | None = None,
    registry: Registry | None = None,
    confidence: float = 0.95,
    fps: int = 8,
    dpi: float = 80.0,
    every: int = 1,
    progress: bool = False,
    bounds: Array | None = None,
) -> int:
    """Write an animation of ``run`` to ``path``, one frame per step ``k = 0 … N`` (or per
    ``every`` steps).

    Each frame is :func:`draw_run` of the run as it stood at step ``k``
    (:func:`run_until`): the true and estimated paths so far, the robot's and the landmarks'
    ellipses, the landmarks estimated so far (each appears when first seen) and the
    sensor's footprint and the world's bounds, titled with the value of ``objective`` on the
    belief at ``k``. Every frame has the view of the last (:func:`animation_frames`), so the
    last frame is :func:`run_figure` of the run (``activeslam simulate --plot``) with that
    title.

    Parameters
    ----------
    run
        The run, of ``N`` steps.
    beliefs
        The ``N + 1`` beliefs of the run, ``k = 0 … N``; collect them with
        ``simulate(…, observers=[OnStep(lambda k, belief: beliefs.append(belief))])``
        (:class:`~activeslam.observers.OnStep`).
    path
        The file: ``.gif`` (Pillow) or ``.mp4`` (needs ``ffmpeg`` on the ``PATH``).
    sensor
        The run's sensor, for its footprint; ``None`` draws none.
    objective
        A registered objective's name, evaluated on each belief for the title (default:
        the registry's default objective).
    registry
        Where the objective is registered (default: the default registry).
    confidence
        The probability mass inside each ellipse.
    fps
        Frames per second, 1 to 100 (:data:`~activeslam.options.ANIMATION_FPS`).
    dpi
        Dots per inch of the frames (the figure is 8.6 × 5.6 inches), 10 to 300
        (:data:`~activeslam.options.ANIMATION_DPI`).
    every
        Draw every ``every``-th step, and always the last: fewer frames for a long run (the
        frames are held in memory until the file is written).
    progress
        Show a progress bar (tqdm) while the frames render.
    bounds
        The world's bounds, drawn as a dotted rectangle in every frame (see :func:`draw_run`).

    Returns
    -------
    int
        The number of frames written: ``N + 1`` with ``every = 1``.

    Raises
    ------
    ConfigurationError
        If ``path`` is neither ``.gif`` nor ``.mp4``, ``.mp4`` is asked for without
        ``ffmpeg``, ``beliefs`` does not hold one belief per step, ``objective`` is not
        registered, or ``fps``, ``dpi`` or ``every`` is out of range.
    """
    from matplotlib.animation import FuncAnimation
    from tqdm.auto import tqdm

    target = Path(path)
    writer = check_animation_settings(target, fps=fps, dpi=dpi, every=every)
    steps = len(run.controls)
    shown_steps = sorted({*range(0, steps, every), steps})
    figure, draw = animation_frames(
        run,
        beliefs,
        sensor=sensor,
        objective=objective,
        registry=registry,
        confidence=confidence,
        bounds=bounds,
        dpi=dpi,
    )

    def drawn(k: int) -> list[Artist]:
        draw(k)
        return []

    movie = FuncAnimation(figure, drawn, frames=shown_steps, blit=False, repeat=False, cache_frame_data=False)
    target.parent.mkdir(parents=True, exist_ok=True)
    with tqdm(
        total=len(shown_steps), desc=target.name, unit="frame", disable=not progress, leave=False
    ) as bar:
        movie.save(target, writer=writer, fps=fps, dpi=dpi, progress_callback=lambda i, n: bar.update())
    return len(shown_steps)


def _distinct(values: Iterable[int]) -> list[str]:
    return [str(value) for value in sorted(set(values))]


def table1_paths_figure(runs: Mapping[tuple[str, int], Run], sim_names: Mapping[int, str]) -> Figure:
    """Fig. 1 of the paper: the runs' paths and 95 % ellipses, one row per scenario, one
    column per Sim, one legend below.

    Parameters
    ----------
    runs
        The runs by ``(scenario, Sim number)``.
    sim_names
        The name of each Sim number, for the panel titles.

    Returns
    -------
    Figure
        Titled with the runs' seed and steps.
    """
    scenarios = list(dict.fromkeys(scenario for scenario, _ in runs))
    sims = sorted({sim for _, sim in runs})
    figure = Figure(figsize=(4.6 * len(sims), 4.3 * len(scenarios) + 1.0), layout="constrained")
    axes = figure.subplots(len(scenarios), len(sims), squeeze=False)
    for row, scenario in enumerate(scenarios):
        for column, sim in enumerate(sims):
            run = runs[(scenario, sim)]
            draw_run(
                axes[row][column],
                run,
                title=f"{scenario}, {sim_names[sim]}\ntrace(P)/M = {run.final_trace_per_state:.4g}",
            )
    handles, labels = _legend_entries(axes.flat)
    figure.legend(handles, labels, loc="outside lower center", ncols=-(-len(labels) // 2), fontsize="small")
    seeds = _distinct(run.seed for run in runs.values())
    steps = _distinct(len(run.controls) for run in runs.values())
    figure.suptitle(
        "Fig. 1: true and estimated paths, 95 % ellipses at the end; "
        f"seed{'s' * (len(seeds) > 1)} {', '.join(seeds)}, {'/'.join(steps)} steps"
    )
    return figure


PanelData = Mapping[str, Mapping[str, Any]]
"""Panel title → label (planner) → that label's data in the panel."""


def _panels(data: PanelData, width: float, height: float) -> tuple[Figure, list[Axes], dict[str, str]]:
    """A figure of one ``width`` × ``height`` axes per panel of ``data``, up to three a row,
    and one colour per label, the same in every panel."""
    columns = min(len(data), 3)
    rows = -(-len(data) // columns)
    figure = Figure(figsize=(width * columns, height * rows), layout="constrained")
    axes = list(figure.subplots(rows, columns, squeeze=False).flat)
    for ax in axes[len(data) :]:
        ax.remove()
    labels = dict.fromkeys(label for panel in data.values() for label in panel)
    return figure, axes[: len(data)], {label: f"C{index % 10}" for index, label in enumerate(labels)}


def _draw_band(
    ax: Axes, x: Array, values: Array, color: str, label: str, limits: tuple[float, float] | None = None
) -> None:
    """The mean over the rows of ``values`` (``(runs, len(x))``) against ``x``, and its 95 %
    t-interval (none for one row), cut to ``limits`` (a share: ``(0, 1)``); where the
    runs agree (the interval has no width) no band is drawn."""
    from scipy import stats

    mean = values.mean(axis=0)
    ax.plot(x, mean, color=color, lw=1.3, label=label)
    if values.shape[0] > 1:
        half = stats.t.ppf(0.975, values.shape[0] - 1) * values.std(axis=0, ddof=1) / np.sqrt(values.shape[0])
        low, high = mean - half, mean + half
        if limits is not None:
            low, high = np.clip(low, *limits), np.clip(high, *limits)
        wide = high > low
        if np.any(wide):
            ax.fill_between(x, low, high, where=wide, color=color, alpha=0.3, lw=0, interpolate=True)


def _draw_bands(
    ax: Axes,
    curves: Mapping[str, Array],
    colors: Mapping[str, str],
    first: int,
    limits: tuple[float, float] | None = None,
) -> None:
    """Mean and 95 % t-interval of the mean over the rows of each curve, from step ``first``
    (cut to ``limits``, see :func:`_draw_band`)."""
    for label, values in curves.items():
        _draw_band(
            ax,
            np.arange(first, values.shape[1], dtype=float),
            values[:, first:],
            colors[label],
            label,
            limits,
        )
    ax.xaxis.set_major_locator(MaxNLocator(integer=True, steps=[1, 2, 5, 10]))
    ax.grid(True, which="both", lw=0.3)


def _band_title(ax: Axes, panel: str, runs: Iterable[int]) -> None:
    """The panel's title, saying over how many seeds its bands are."""
    seeds = _distinct(runs)
    band = "one seed, no interval" if seeds == ["1"] else f"mean and 95 % CI over {'/'.join(seeds)} seeds"
    ax.set_title(f"{panel}: {band}" if len(panel) <= 16 else f"{panel}\n{band}", fontsize="medium")


def _legend_below(figure: Figure, axes: Iterable[Axes]) -> None:
    """One legend below the panels, each label once."""
    handles, labels = _legend_entries(axes)
    figure.legend(handles, labels, loc="outside lower center", ncols=min(len(labels), 4), fontsize="small")


def _band_figure(
    histories: Mapping[str, Mapping[str, Array]], ylabel: str, limits: tuple[float, float] | None = None
) -> tuple[Figure, dict[str, str]]:
    """One panel per key of ``histories`` with a band (:func:`_draw_bands`) per curve over
    all the steps, its title saying over how many seeds, and one legend below the panels
    (what :func:`trace_band_figure` and :func:`coverage_band_figure` share); and the colour
    of each label."""
    figure, axes, colors = _panels(histories, 6.0, 4.4)
    for ax, (panel, curves) in zip(axes, histories.items(), strict=True):
        _draw_bands(ax, curves, colors, 0, limits)
        ax.set_xlabel("step k")
        ax.set_ylabel(ylabel)
        _band_title(ax, panel, (v.shape[0] for v in curves.values()))
    _legend_below(figure, axes)
    return figure, colors


def trace_band_figure(histories: Mapping[str, Mapping[str, Array]]) -> Figure:
    """trace(P)/M against time: the mean and its 95 % t-interval over seeds, one panel per
    key of ``histories``, one curve per inner key, on a log scale with the second half of
    the run enlarged on a linear scale in an inset (runs of 4 steps or more), where the
    bands are wide enough to see; one legend below the panels.

    Parameters
    ----------
    histories
        Panel title → curve label → ``(seeds, steps + 1)`` trace(P)/M, one row per seed (no
        band for one seed). Panels and curves are drawn in the mappings' order; a label has
        one colour in every panel.

    Returns
    -------
    Figure
        One axes per panel.
    """
    figure, colors = _band_figure(histories, "trace(P)/M")
    for ax, curves in zip(figure.axes, histories.values(), strict=True):
        ax.set_yscale("log")
        steps = max(v.shape[1] for v in curves.values()) - 1
        if steps >= 4:  # the inset sits top right, where a decaying curve leaves room
            inset = ax.inset_axes((0.42, 0.45, 0.55, 0.42))
            _draw_bands(inset, curves, colors, steps // 2)
            inset.set_title(f"k ≥ {steps // 2}, linear scale", fontsize="x-small")
            inset.tick_params(labelsize="x-small")
    return figure


def coverage_band_figure(coverage: Mapping[str, Mapping[str, Array]]) -> Figure:
    """The mapped fraction (landmarks mapped / landmarks in the world) against time: the
    mean and its 95 % t-interval over seeds (cut to 0 … 100 %, and not drawn where the runs
    agree), one panel per key of ``coverage``, one curve per inner key, on a linear scale
    from 0 to 100 %; one legend below the panels. It
    shows what trace(P)/M hides: how much of the world each planner discovered, and when.

    Parameters
    ----------
    coverage
        Panel title → curve label → ``(seeds, steps + 1)`` mapped fractions in ``[0, 1]``,
        one row per seed (no band for one seed). Panels and curves are drawn in the
        mappings' order; a label has one colour in every panel.

    Returns
    -------
    Figure
        One axes per panel.
    """
    figure, _ = _band_figure(coverage, "mapped fraction", SHARE)
    for ax in figure.axes:
        ax.set_ylim(-0.02, 1.02)
        ax.yaxis.set_major_formatter(PercentFormatter(1.0))
    return figure


SHARE = (0.0, 1.0)
"""Where a share lies: a band of the mapped fraction is cut to it."""

MAPPED_FRACTION = "mapped fraction"
"""The name of the quantity :func:`distance_band_figure` draws as a share, 0 to 100 %."""

DistanceBands = Mapping[str, Mapping[str, tuple[Array, Array]]]
"""Panel title → curve label → ``(distances, values)``: ``(points,)`` distances travelled
[m] and ``(seeds, points)`` a quantity at each, one row per seed."""


def distance_band_figure(panels: Mapping[str, DistanceBands]) -> Figure:
    """Quantities against the distance travelled, as EM-exploration (Wang and Englot, ISRR
    2017) compares exploration: the mean and its 95 % t-interval over seeds, one row of
    panels per key of ``panels`` (a scenario, say), one panel per quantity, one curve per
    label; one legend below the panels. The quantity :data:`MAPPED_FRACTION` is drawn from
    0 to 100 %, any other on a log scale shared by the panels of its row (so that the world
    uncertainty and the world error, the filter's belief and the truth, read on one scale).

    Parameters
    ----------
    panels
        Row title → quantity (the y label) → label → ``(distances, values)``
        (:data:`DistanceBands`). Rows, panels and curves are drawn in the mappings' order;
        a label has one colour in every panel.

    Returns
    -------
    Figure
        One axes per panel.
    """
    flat = {
        f"{row} · {quantity}": curves
        for row, quantities in panels.items()
        for quantity, curves in quantities.items()
    }
    figure, axes, colors = _panels(flat, 6.0, 4.4)
    places = iter(axes)
    for row, quantities in panels.items():
        logged: list[Axes] = []
        for quantity, curves in quantities.items():
            ax = next(places)
            share = SHARE if quantity == MAPPED_FRACTION else None
            for label, (distances, values) in curves.items():
                _draw_band(ax, distances, values, colors[label], label, share)
            ax.grid(True, which="both", lw=0.3)
            ax.set_xlabel("distance travelled [m]")
            ax.set_ylabel(quantity)
            _band_title(ax, row, (v.shape[0] for _, v in curves.values()))
            if quantity == MAPPED_FRACTION:
                ax.set_ylim(-0.02, 1.02)
                ax.yaxis.set_major_formatter(PercentFormatter(1.0))
            else:
                ax.set_yscale("log")
                logged.append(ax)
        for ax in logged[1:]:
            ax.sharey(logged[0])
    _legend_below(figure, axes)
    return figure


def distribution_figure(values: Mapping[str, Mapping[str, Sequence[float]]], ylabel: str) -> Figure:
    """The spread of a final metric per planner: a box (quartiles, whiskers to 1.5 IQR) and
    every run as a dot, one panel per key of ``values``, one box per inner key.

    Parameters
    ----------
    values
        Panel title → planner label → the metric of each run (values that are not finite
        are left out). Panels and boxes are drawn in the mappings' order; a label has one
        colour in every panel.
    ylabel
        The label of the y axes.

    Returns
    -------
    Figure
        One axes per panel.
    """
    figure, axes, colors = _panels(values, 5.0, 4.0)
    jitter = np.random.default_rng(0)
    for ax, (panel, boxes) in zip(axes, values.items(), strict=True):
        data = [np.asarray(v, dtype=float) for v in boxes.values()]
        data = [d[np.isfinite(d)] for d in data]
        ax.boxplot(data, showfliers=False, medianprops={"color": "black"})
        for position, (label, d) in enumerate(zip(boxes, data, strict=True), start=1):
            ax.plot(
                position + jitter.uniform(-0.12, 0.12, d.size), d, ".", color=colors[label], alpha=0.6, ms=5
            )
        ax.set_xticks(range(1, len(boxes) + 1), list(boxes), rotation=20, ha="right", fontsize="small")
        ax.set_ylabel(ylabel)
        ax.set_title(panel, fontsize="medium")
        ax.grid(True, axis="y", lw=0.3)
    return figure


def check_figure_path(path: str | Path) -> str:
    """The file type of a figure to ``path``, by its suffix, if matplotlib writes it (what
    ``simulate --plot`` checks before its run).

    Raises
    ------
    ConfigurationError
        If the suffix is missing or no type matplotlib writes.
    """
    from matplotlib.backend_bases import FigureCanvasBase

    types = sorted(FigureCanvasBase.get_supported_filetypes())
    suffix = Path(path).suffix.lower().removeprefix(".")
    if suffix not in types:
        given = f"not {Path(path).suffix!r}" if suffix else "and it has none"
        raise ConfigurationError(
            f"{path}: a figure's type is its suffix, one of {', '.join('.' + t for t in types)}; {given}"
        )
    return suffix


def figure_pixels(figure: Figure, dpi: float = 80.0) -> NDArray[np.uint8]:
    """``figure`` drawn at ``dpi`` as an RGB image, ``(height, width, 3)``: a frame as
    :func:`animate` writes it (at its default ``dpi``), in memory."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    figure.set_dpi(dpi)
    canvas = FigureCanvasAgg(figure)
    canvas.draw()
    return np.array(canvas.buffer_rgba())[:, :, :3]


def save_figure(figure: Figure, path: str | Path) -> Path:
    """Write ``figure`` to ``path``, creating its folders.

    Parameters
    ----------
    figure
        The figure.
    path
        The file; its suffix (``.png``, ``.pdf``, ``.svg`` …) sets the format.

    Returns
    -------
    Path
        ``path``.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(target, dpi=150)
    return target
