"""Animations of a run: one frame per step, the last one the figure of ``simulate --plot``,
and bad requests refused in one line."""

from __future__ import annotations

import io

import numpy as np
import pytest
from PIL import Image

from activeslam import get_planner, load_scenario, simulate
from activeslam.cli import main
from activeslam.errors import ConfigurationError
from activeslam.observers import OnStep
from activeslam.plot import animate, animation_title, metric_label, run_figure, run_until
from tolerances import GIF_PALETTE_SHARE

STEPS = 4
DPI = 80
FIGURE_INCHES = (8.6, 5.6)
STROKE = 64
"""A pixel differs between two renderings when a channel moves by more than this (of 255):
a line or a glyph, not the GIF's palette of 256 colours shading an anti-aliased edge."""


@pytest.fixture(scope="module")
def recorded():
    """A short run on a scenario whose sensor has a limited range, with its beliefs."""
    scenario = load_scenario("paper-3")
    beliefs = []
    run = simulate(
        scenario,
        get_planner("greedy"),
        steps=STEPS,
        seed=2,
        observers=[OnStep(lambda k, b: beliefs.append(b))],
    )
    return scenario, run, beliefs


def frames_of(path):
    frames = []
    with Image.open(path) as image:
        for index in range(image.n_frames):
            image.seek(index)
            frames.append(np.asarray(image.convert("RGB"), dtype=float))
    return frames


def changed_pixels(image, other):
    """The fraction of pixels where ``image`` and ``other`` differ by more than a palette's shading."""
    return float((np.abs(image - other).max(axis=-1) > STROKE).mean())


def picture(figure):
    buffer = io.BytesIO()
    figure.savefig(buffer, format="png", dpi=DPI)
    return np.asarray(Image.open(buffer).convert("RGB"), dtype=float)


def test_an_animation_has_one_frame_per_step_and_ends_on_the_run_figure(recorded, tmp_path):
    scenario, run, beliefs = recorded
    path = tmp_path / "run.gif"
    assert animate(run, beliefs, path, sensor=scenario.sensor, dpi=DPI) == STEPS + 1
    frames = frames_of(path)
    assert len(frames) == STEPS + 1
    assert frames[0].shape == (round(FIGURE_INCHES[1] * DPI), round(FIGURE_INCHES[0] * DPI), 3)
    title = animation_title(run, STEPS, metric_label("trace"), run.final_trace)
    simulate_plot = picture(run_figure(run, sensor=scenario.sensor, title=title))
    assert changed_pixels(frames[-1], simulate_plot) <= GIF_PALETTE_SHARE
    assert changed_pixels(frames[0], simulate_plot) > 0.001


def test_a_frame_is_the_run_as_it_stood_at_its_step(recorded):
    _, run, beliefs = recorded
    early = run_until(run, 1, beliefs[1])
    assert len(early.controls) == 1
    assert early.true_poses.shape == (2, 3)
    assert early.final_trace == run.trace[1]
    assert run_until(run, STEPS, beliefs[STEPS]).final_trace == run.final_trace
    with pytest.raises(ConfigurationError, match="step 5 is not a step of a run of 4 steps"):
        run_until(run, STEPS + 1, beliefs[-1])


def test_every_nth_step_keeps_the_first_and_the_last(recorded, tmp_path):
    scenario, run, beliefs = recorded
    path = tmp_path / "run.gif"
    assert animate(run, beliefs, path, sensor=scenario.sensor, dpi=DPI, every=3) == 3  # steps 0, 3, 4
    frames = frames_of(path)
    assert len(frames) == 3
    title = animation_title(run, STEPS, metric_label("trace"), run.final_trace)
    last = picture(run_figure(run, sensor=scenario.sensor, title=title))
    assert changed_pixels(frames[-1], last) <= GIF_PALETTE_SHARE


@pytest.mark.parametrize(
    ("option", "says"),
    [
        ({"fps": 0}, "fps must be at least 1, got 0"),
        ({"every": 0}, "every must be at least 1, got 0"),
        ({"dpi": -5.0}, "dpi must be at least 10.0, got -5.0"),
    ],
)
def test_animate_refuses_options_out_of_range(recorded, tmp_path, option, says):
    _, run, beliefs = recorded
    with pytest.raises(ConfigurationError, match=says):
        animate(run, beliefs, tmp_path / "run.gif", **option)
    assert not list(tmp_path.iterdir())


def test_animate_refuses_a_wrong_file_type_and_missing_beliefs(recorded, tmp_path):
    _, run, beliefs = recorded
    with pytest.raises(ConfigurationError, match=r"written as \.gif or \.mp4, not '\.avi'"):
        animate(run, beliefs, tmp_path / "run.avi")
    with pytest.raises(ConfigurationError, match="a run of 4 steps has 5 beliefs, got 4"):
        animate(run, beliefs[:-1], tmp_path / "run.gif")
    assert not list(tmp_path.iterdir())


def test_the_animate_command_writes_a_gif_and_names_a_missing_ffmpeg(tmp_path, capsys, monkeypatch):
    out = tmp_path / "run.gif"
    argv = ["animate", "paper-3", "--planner", "greedy", "--steps", "2", "--dpi", str(DPI)]
    assert main([*argv, "--out", str(out)]) == 0
    assert len(frames_of(out)) == 3
    assert "3 frames" in capsys.readouterr().out
    monkeypatch.setattr("matplotlib.animation.writers.is_available", lambda name: name != "ffmpeg")
    monkeypatch.setattr("activeslam.cli.simulate", lambda *a, **k: pytest.fail("ran before refusing"))
    assert main([*argv, "--out", str(tmp_path / "run.mp4")]) == 2
    error = capsys.readouterr().err
    needs = "writing .mp4 needs ffmpeg on the PATH; write a .gif"
    assert error.strip().splitlines() == [f"activeslam animate: error: --out {tmp_path / 'run.mp4'}: {needs}"]


def test_the_animate_command_refuses_a_seed_a_store_could_not_keep_before_running(
    tmp_path, capsys, monkeypatch
):
    """``--seed`` is checked as ``simulate`` checks it, before the run."""
    monkeypatch.setattr("activeslam.cli.simulate", lambda *a, **k: pytest.fail("ran before refusing"))
    argv = [
        "animate",
        "paper-3",
        "--planner",
        "greedy",
        "--seed",
        str(2**63),
        "--out",
        str(tmp_path / "a.gif"),
    ]
    assert main(argv) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1
    assert error[0].startswith("activeslam animate: error: argument --seed: must be at most ")
    assert not list(tmp_path.iterdir())


def test_every_frame_has_the_last_frames_view_and_the_worlds_bounds():
    """The view does not jump while the paths grow (paper-7's did, from -13…19 m to -10…12 m)."""
    from matplotlib.patches import Rectangle

    from activeslam.plot import animation_frames

    scenario = load_scenario("paper-7")
    beliefs = []
    run = simulate(
        scenario,
        get_planner("circular", index=4),
        steps=30,
        seed=0,
        observers=[OnStep(lambda k, b: beliefs.append(b))],
    )
    bounds = np.array([[-30.0, -25.0], [30.0, 25.0]])
    figure, draw = animation_frames(run, beliefs, sensor=scenario.sensor, bounds=bounds)
    views = []
    for k in (0, 1, 10, 30):
        draw(k)
        figure.draw_without_rendering()
        (ax,) = figure.axes
        views.append((ax.get_xlim(), ax.get_ylim()))
        (wall,) = [p for p in ax.patches if isinstance(p, Rectangle)]
        assert (wall.get_x(), wall.get_y()) == (-30.0, -25.0)
    assert all(view == views[-1] for view in views)
    (x_low, x_high), (y_low, y_high) = views[-1]
    assert x_low <= -30
    assert y_low <= -25
    assert x_high >= 30
    assert y_high >= 25


def test_the_ellipses_are_drawn_above_the_markers(recorded):
    from matplotlib.patches import Ellipse

    _, run, _ = recorded
    (ax,) = run_figure(run).axes
    ellipses = [p for p in ax.patches if isinstance(p, Ellipse)]
    assert ellipses
    assert min(e.get_zorder() for e in ellipses) > max(line.get_zorder() for line in ax.lines)


def test_drawing_the_frames_logs_no_warning(recorded, caplog):
    """matplotlib logs a warning (on stderr, beside the command's one line) where an axes with
    an equal aspect is given both limits; the frames avoid that."""
    import logging

    from activeslam.plot import animation_frames

    scenario, run, beliefs = recorded
    figure, draw = animation_frames(run, beliefs, sensor=scenario.sensor)
    with caplog.at_level(logging.WARNING):
        for k in range(STEPS + 1):
            draw(k)
            figure.draw_without_rendering()
    assert not caplog.records
