"""A run's trajectory files: evo reads the TUM paths back and its APE is the run's
robot RMSE; the landmark table holds the final estimates beside the truth; the command
line writes them, and refuses a folder it cannot write in one line."""

from __future__ import annotations

import csv
import math

import numpy as np
import pytest
from evo.core import metrics as evo_metrics
from evo.tools import file_interface

from activeslam import get_motion_model, get_planner, load_scenario, simulate
from activeslam.cli import main
from activeslam.errors import ConfigurationError
from activeslam.models import DEFAULT_SAMPLE_TIME, sample_time_of
from activeslam.trajectories import LANDMARK_COLUMNS, TRAJECTORY_FILES, tum_rows, write_trajectories
from tolerances import EXACT_TOLERANCE


def evo_ape(folder):
    """evo's APE (translation, no alignment) of ``estimated.tum`` against ``true.tum``: the
    root mean square of the position error, as evo computes it."""
    reference = file_interface.read_tum_trajectory_file(folder / "true.tum")
    estimate = file_interface.read_tum_trajectory_file(folder / "estimated.tum")
    ape = evo_metrics.APE(evo_metrics.PoseRelation.translation_part)
    ape.process_data((reference, estimate))
    return ape.get_statistic(evo_metrics.StatisticsType.rmse), reference, estimate


@pytest.mark.parametrize(("scenario", "planner"), [("paper-3", "greedy"), ("world-35", "explore")])
def test_evo_reads_the_paths_and_its_ape_is_the_robot_rmse(tmp_path, scenario, planner):
    run = simulate(load_scenario(scenario), get_planner(planner), steps=30, seed=4)
    files = run.write_tum(tmp_path)
    assert [files.estimated.name, files.true.name, files.landmarks.name] == list(TRAJECTORY_FILES)
    rmse, reference, estimate = evo_ape(tmp_path)
    assert rmse == pytest.approx(run.robot_rmse, rel=EXACT_TOLERANCE)
    np.testing.assert_array_equal(reference.positions_xyz[:, :2], run.true_poses[:, :2])
    np.testing.assert_array_equal(estimate.positions_xyz[:, :2], run.est_poses[:, :2])
    np.testing.assert_array_equal(estimate.timestamps, np.arange(31) * run.sample_time)
    yaw = np.unwrap(estimate.get_orientations_euler()[:, 2])  # evo's (roll, pitch, yaw)
    np.testing.assert_allclose(yaw, np.unwrap(run.est_poses[:, 2]), rtol=0, atol=EXACT_TOLERANCE)


def test_the_landmark_table_holds_the_final_estimates_beside_the_truth(tmp_path):
    run = simulate(load_scenario("world-35"), get_planner("circular", index=3), steps=40, seed=1)
    assert 0 < run.mapped < run.num_landmarks  # both kinds of row are checked
    with (run.write_tum(tmp_path).landmarks).open(newline="", encoding="utf-8") as file:
        rows = list(csv.DictReader(file))
    assert tuple(rows[0]) == LANDMARK_COLUMNS
    assert [int(r["id"]) for r in rows] == list(range(run.num_landmarks))
    belief = run.final_belief
    for row in rows:
        landmark = int(row["id"])
        assert [float(row["x_true"]), float(row["y_true"])] == run.landmarks[landmark].tolist()
        assert row["mapped"] == str(int(landmark in belief.landmark_ids))
        if landmark in belief.landmark_ids:
            cov = belief.landmark_cov(landmark)
            assert [float(row["x"]), float(row["y"])] == belief.landmark_mean(landmark).tolist()
            assert [float(row[k]) for k in ("var_x", "cov_xy", "var_y")] == [cov[0, 0], cov[0, 1], cov[1, 1]]
        else:
            assert [row[k] for k in LANDMARK_COLUMNS[4:]] == [""] * 5


def test_tum_rows_stamp_each_pose_with_its_time_and_heading():
    poses = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, math.pi / 2], [3.0, -1.0, math.pi]])
    rows = tum_rows(poses, 0.5)
    np.testing.assert_array_equal(rows[:, 0], [0.0, 0.5, 1.0])
    np.testing.assert_array_equal(rows[:, 1:4], np.column_stack([poses[:, :2], np.zeros(3)]))
    np.testing.assert_allclose(
        rows[:, 4:], [[0, 0, 0, 1], [0, 0, math.sqrt(0.5), math.sqrt(0.5)], [0, 0, 1, 0]], atol=1e-16
    )


def test_the_sample_time_is_the_motion_models_and_one_step_without_one():
    assert sample_time_of(get_motion_model("unicycle", dt=0.25)) == 0.25
    increments = get_motion_model("odometry")
    assert not hasattr(increments, "dt")
    assert sample_time_of(increments) == DEFAULT_SAMPLE_TIME


@pytest.mark.parametrize("dt", [0.0, -1.0, math.nan, math.inf, "1", True])
def test_a_bad_sample_time_is_refused_before_anything_is_written(tmp_path, dt):
    run = simulate(load_scenario("paper-3"), get_planner("circular"), steps=2)
    with pytest.raises(ConfigurationError, match="dt must be a positive number"):
        write_trajectories(run, tmp_path / "out", dt)
    assert not (tmp_path / "out").exists()


def test_simulate_writes_the_trajectories(tmp_path, capsys):
    folder = tmp_path / "new" / "run"
    argv = ["simulate", "paper-7", "--planner", "greedy", "--steps", "12", "--seed", "3"]
    assert main([*argv, "--trajectory", str(folder)]) == 0
    assert f"trajectories in     {folder}" in capsys.readouterr().out
    run = simulate(load_scenario("paper-7"), get_planner("greedy"), steps=12, seed=3)
    rmse, _, _ = evo_ape(folder)
    assert rmse == pytest.approx(run.robot_rmse, rel=EXACT_TOLERANCE)


def test_simulate_refuses_a_trajectory_folder_that_is_a_file_before_the_run(tmp_path, capsys):
    file = tmp_path / "taken"
    file.write_text("", encoding="utf-8")
    assert main(["simulate", "paper-3", "--planner", "greedy", "--trajectory", str(file)]) == 2
    err = capsys.readouterr().err
    assert err.strip() == f"activeslam simulate: error: --trajectory {file}: not a folder"
