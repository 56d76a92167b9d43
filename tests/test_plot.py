"""Figures: what each one draws (legend entries, titles, the sensor's footprint, panel and
planner order, bands) and that the commands write them."""

from __future__ import annotations

import math
from importlib import resources

import numpy as np
import pytest
from matplotlib.collections import PolyCollection
from matplotlib.patches import Ellipse as EllipsePatch
from matplotlib.patches import Rectangle, Wedge

from activeslam import get_planner, get_sensor_model, load_scenario, plot, simulate
from activeslam.cli import main
from activeslam.plot import (
    coverage_band_figure,
    distribution_figure,
    metric_label,
    run_figure,
    table1_paths_figure,
    trace_band_figure,
)
from activeslam.report import Report, report_figures
from activeslam.runs import OWN_METRIC, RunSpec, RunSummary
from activeslam.scenario import scenario_from_tables

ELLIPSE_ENTRIES = {"95 % ellipse of the robot", "95 % ellipses of the landmarks"}


@pytest.fixture(scope="module")
def run():
    return simulate(load_scenario("paper-3"), get_planner("greedy"), steps=6, seed=3)


def legend_labels(figure):
    return [text.get_text() for legend in figure.legends for text in legend.get_texts()]


def wedges(ax):
    return [patch for patch in ax.patches if isinstance(patch, Wedge)]


@pytest.mark.parametrize(
    ("name", "label"),
    [
        ("trace", "trace(P)"),
        ("trace_per_state", "trace(P)/M"),
        ("logdet", "log det(P)"),
        ("max_eig", "λ_max(P)"),
        ("landmark_trace_per_state", "trace(P_L)/M_L"),
        ("landmark_max_eig", "λ_max(P_L)"),
        (OWN_METRIC, "each run's own objective"),
        ("a_plugin_metric", "a_plugin_metric"),
    ],
)
def test_metric_labels_are_for_readers(name, label):
    assert metric_label(name) == label


def test_a_run_figure_tells_truth_from_estimate_and_names_its_run(run):
    figure = run_figure(run)
    (ax,) = figure.axes
    assert ax.get_title().startswith("greedy on paper-3, seed 3, 6 steps")
    labels = legend_labels(figure)
    assert {"true path", "estimated path", "start", "true end", "estimated end"} <= set(labels)
    assert {"true landmarks", "estimated landmarks", *ELLIPSE_ENTRIES} <= set(labels)
    lines = {line.get_label(): line for line in ax.lines}
    truth, estimate = lines["true path"], lines["estimated path"]
    assert (truth.get_linestyle(), estimate.get_linestyle()) == ("-", "--")
    assert truth.get_color() != estimate.get_color()
    ellipses = [patch for patch in ax.patches if isinstance(patch, EllipsePatch)]
    assert len(ellipses) == 1 + run.final_belief.num_landmarks
    assert not wedges(ax)  # paper-3's sensor sees everything: no footprint


@pytest.mark.parametrize(
    ("max_range", "field_of_view", "span", "words"),
    [
        (8.0, 2.0, math.degrees(2.0), "range 8 m, field of view 115°"),
        (8.0, None, 360.0, "range 8 m"),
        (None, 2.0, math.degrees(2.0), "unlimited range, field of view 115°"),
    ],
)
def test_the_sensor_footprint_is_drawn_at_the_final_true_pose(run, max_range, field_of_view, span, words):
    sensor = get_sensor_model(
        "range_bearing", noise_std=[1.5, 0.02], max_range=max_range, field_of_view=field_of_view
    )
    figure = run_figure(run, sensor=sensor)
    (wedge,) = wedges(figure.axes[0])
    final = run.true_poses[-1]
    assert wedge.center == pytest.approx(final[:2])
    assert wedge.theta2 - wedge.theta1 == pytest.approx(span)
    assert (wedge.theta1 + wedge.theta2) / 2 == pytest.approx(math.degrees(final[2]))
    farthest = np.max(np.hypot(*(run.landmarks - final[:2]).T))
    assert wedge.r == pytest.approx(8.0) if max_range else wedge.r >= farthest
    assert f"sensor at the end: {words}" in legend_labels(figure)


def test_fig1_names_seed_and_steps_and_has_one_legend_with_the_ellipses(run):
    figure = table1_paths_figure({("paper-3", 1): run, ("paper-3", 0): run}, {0: "Sim 0: a", 1: "Sim 1: b"})
    assert figure.get_suptitle().endswith("seed 3, 6 steps")
    assert [ax.get_title().splitlines()[0] for ax in figure.axes] == [
        "paper-3, Sim 0: a",
        "paper-3, Sim 1: b",
    ]
    (legend,) = figure.legends
    labels = [text.get_text() for text in legend.get_texts()]
    assert set(labels) >= ELLIPSE_ENTRIES
    assert len(labels) == len(set(labels))


def fills(ax):
    return [c for c in ax.collections if isinstance(c, PolyCollection)]


def test_trace_bands_show_with_an_enlarged_tail_and_one_colour_per_planner():
    rng = np.random.default_rng(0)
    histories = {
        "second": {"greedy": rng.uniform(1, 2, (4, 11)), "circular": rng.uniform(1, 2, (4, 11))},
        "first": {"circular": rng.uniform(1, 2, (1, 11))},
    }
    figure = trace_band_figure(histories)
    two, one = figure.axes
    assert two.get_title() == "second: mean and 95 % CI over 4 seeds"
    assert one.get_title() == "first: one seed, no interval"
    assert (len(fills(two)), len(fills(one))) == (2, 0)
    assert two.get_yscale() == "log"
    assert two.get_ylabel() == "trace(P)/M"
    (inset,) = two.child_axes
    assert inset.get_title() == "k ≥ 5, linear scale"
    assert inset.get_yscale() == "linear"
    assert len(fills(inset)) == 2
    assert inset.lines[0].get_xdata()[0] == 5

    def colour(ax, label):
        return next(line.get_color() for line in ax.lines if line.get_label() == label)

    assert colour(two, "circular") == colour(one, "circular") != colour(two, "greedy")
    assert legend_labels(figure) == ["greedy", "circular"]


def test_coverage_bands_show_the_mapped_fraction_on_a_linear_scale_with_one_colour_per_planner():
    coverage = {
        "first": {
            "greedy": np.array([[0.0, 0.5, 1.0], [0.0, 0.5, 0.5]]),
            "circular": np.array([[0.0, 0.0, 0.5]]),
        },
        "second": {"circular": np.array([[0.5, 0.5, 0.5], [0.5, 1.0, 1.0]])},
    }
    figure = coverage_band_figure(coverage)
    first, second = figure.axes
    assert first.get_title() == "first: mean and 95 % CI over 1/2 seeds"
    assert (len(fills(first)), len(fills(second))) == (1, 1)  # no band for circular's one seed
    assert {ax.get_ylabel() for ax in figure.axes} == {"mapped fraction"}
    assert (first.get_yscale(), first.get_ylim(), first.child_axes) == ("linear", (-0.02, 1.02), [])
    assert first.yaxis.get_major_formatter()(0.5, 0) == "50%"

    def line(ax, label):
        return next(line for line in ax.lines if line.get_label() == label)

    np.testing.assert_array_equal(line(first, "greedy").get_ydata(), [0.0, 0.5, 0.75])
    np.testing.assert_array_equal(line(second, "circular").get_ydata(), [0.5, 0.75, 0.75])
    assert line(first, "circular").get_color() == line(second, "circular").get_color()
    assert legend_labels(figure) == ["greedy", "circular"]


def test_a_distribution_keeps_the_given_order_and_drops_values_that_are_not_finite():
    figure = distribution_figure({"panel": {"b": [1.0, 2.0, math.nan], "a": [3.0, 4.0]}}, "trace(P)")
    (ax,) = figure.axes
    assert [tick.get_text() for tick in ax.get_xticklabels()] == ["b", "a"]
    assert ax.get_ylabel() == "trace(P)"
    assert [line.get_xdata().size for line in ax.lines if line.get_marker() == "."] == [2, 2]


def stored_run(scenario, steps, objective, planner, options=()):
    value = 1.0 + steps + len(planner)
    return RunSummary(
        spec=RunSpec(scenario, planner, options, steps, 0, objective, '{"run": {}}'),
        final_trace=value,
        final_trace_per_state=value / 5,
        trace_per_state=list(np.linspace(1.0, value / 5, steps + 1)),
        decision_seconds=[0.001] * steps,
        final_objectives={"trace": value, "trace_per_state": value / 5, "logdet": -value},
        states=5,
    )


def test_report_figures_order_panels_by_scenario_steps_objective_and_planners_alike():
    outcomes = [
        stored_run(scenario, steps, objective, planner, options)
        for scenario in ("s2", "s1")
        for steps in (20, 8)
        for objective in ("trace", "logdet")
        for planner, options in (("greedy", ()), ("hybrid", (("horizon", 3),)), ("circular", (("index", 2),)))
        if not (planner == "greedy" and steps == 20)
    ]
    figures = report_figures(Report.of(outcomes, metric="trace_per_state", baseline="hybrid"))
    distribution, trace = figures["distribution.png"], figures["trace.png"]
    assert "coverage.png" not in figures  # no run has its landmarks mapped per step
    titles = [
        f"{scenario}, {steps} steps, objective {label}"
        for scenario in ("s1", "s2")
        for steps in (8, 20)
        for label in ("log det(P)", "trace(P)")
    ]
    assert [ax.get_title() for ax in distribution.axes] == titles
    assert [ax.get_title().splitlines()[0] for ax in trace.axes] == titles
    assert {ax.get_ylabel() for ax in distribution.axes} == {"trace(P)/M at the last step"}
    for ax in distribution.axes:
        planners = [tick.get_text() for tick in ax.get_xticklabels()]
        everyone = ["hybrid(horizon=3)", "circular(index=2)", "greedy"]
        assert planners == [p for p in everyone if p in planners]  # the baseline first, the rest by label
    own = report_figures(Report.of(outcomes))["distribution.png"]
    assert own.axes[0].get_ylabel() == "each run's own objective at the last step"


def scenario_with_a_limited_sensor(tmp_path):
    text = (resources.files("activeslam") / "scenarios" / "paper-3.toml").read_text(encoding="utf-8")
    path = tmp_path / "limited.toml"
    path.write_text(text.replace("[sensor]\n", "[sensor]\nmax_range = 8.0\nfield_of_view = 2.0\n"), "utf-8")
    return path


def test_simulate_plot_writes_a_png_with_the_sensor_footprint(capsys, tmp_path, monkeypatch):
    drawn = []
    save = plot.save_figure
    monkeypatch.setattr(plot, "save_figure", lambda figure, path: drawn.append(figure) or save(figure, path))
    target = tmp_path / "run.png"
    scenario = scenario_with_a_limited_sensor(tmp_path)
    argv = [
        "simulate",
        str(scenario),
        "--planner",
        "circular",
        "--steps",
        "5",
        "--seed",
        "2",
        "--plot",
        str(target),
    ]
    assert main(argv) == 0
    assert "figure written to" in capsys.readouterr().out
    assert target.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (ax,) = drawn[0].axes
    assert ax.get_title().startswith("circular on limited, seed 2, 5 steps")
    (wedge,) = wedges(ax)
    assert wedge.r == pytest.approx(8.0)


def test_the_world_bounds_are_drawn_where_given(run):
    def rectangles(figure):
        return [p for p in figure.axes[0].patches if isinstance(p, Rectangle)]

    assert rectangles(run_figure(run)) == []
    (drawn,) = rectangles(run_figure(run, bounds=np.array([[-1.0, -2.0], [9.0, 6.0]])))
    assert drawn.get_xy() == (-1.0, -2.0)
    assert (drawn.get_width(), drawn.get_height()) == (10.0, 8.0)
    assert drawn.get_label() == "world bounds"


def test_spurious_landmarks_are_drawn_apart_from_the_world_s():
    """Under ``nearest`` with clutter the map holds landmarks of no world landmark: they are
    their own legend entry, one marker each, and the estimated ones are the world's."""
    tables = {name: dict(t) for name, t in load_scenario("world-35").document.items()}
    tables["association"] = {"method": "nearest"}
    tables["sensor"] = {**tables["sensor"], "clutter_rate": 2.0}
    cluttered = simulate(
        scenario_from_tables(tables, name="cluttered"), get_planner("greedy"), steps=15, seed=1
    )
    assert cluttered.spurious > 0
    lines = {line.get_label(): line for line in run_figure(cluttered).axes[0].lines}
    assert len(lines["spurious landmarks"].get_xdata()) == cluttered.spurious
    assert len(lines["estimated landmarks"].get_xdata()) == cluttered.mapped
