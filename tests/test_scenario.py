"""Scenario files: the built-ins load, and every bad file gets an error naming the field."""

from __future__ import annotations

import copy
import tomllib
from importlib import resources

import numpy as np
import pytest

from activeslam import ConfigurationError, ScenarioError, load_scenario
from activeslam.ekf import DEFAULT_ITERATIONS, FilterSettings
from activeslam.scenario import builtin_scenarios, parse_scenario, scenario_from_tables, with_filter_update

GOOD = """
[motion]
model = "unicycle"
dt = 0.5
noise_std = [0.1, 0.05]

[sensor]
model = "range_bearing"
noise_std = [0.2, 0.02]
max_range = 30.0

[robot]
pose = [0.0, 0.0, 0.0]
pose_std = [0.01, 0.01, 0.005]

[landmarks]
positions = [[5.0, 5.0], [7.0, 0.0], [0.0, 8.0]]

[controls]
set = [[1.0, -0.5], [1.0, 0.0], [1.0, 0.5]]

[run]
steps = 20
truth_noise = false
"""


def tables() -> dict:
    return tomllib.loads(GOOD)


def test_builtin_scenarios_are_paper_shaped():
    assert {"paper-3", "paper-7"} <= set(builtin_scenarios())
    for name, count in [("paper-3", 3), ("paper-7", 7)]:
        scenario = load_scenario(name)
        assert scenario.num_landmarks == count
        assert scenario.controls.shape == (count, 2)
        assert np.unique(scenario.controls[:, 0]).size == 1  # one speed, several turn rates
        # near bearing-only: σ_r far above range × σ_θ at the scenario's distances
        sigma_r, sigma_theta = np.sqrt(np.diag(scenario.sensor.noise_cov))
        farthest = np.linalg.norm(scenario.landmarks - scenario.pose[:2], axis=1).max()
        assert sigma_r > 5 * farthest * sigma_theta
        # all landmarks visible from the start
        assert scenario.sensor.visible(scenario.pose, scenario.landmarks).all()


def test_a_good_file_loads_with_all_fields(tmp_path):
    path = tmp_path / "good.toml"
    path.write_text(GOOD)
    scenario = load_scenario(path)
    assert scenario.name == "good"
    assert scenario.steps == 20
    assert scenario.truth_noise is False
    assert scenario.sensor.max_range == 30.0
    np.testing.assert_array_equal(scenario.controls[:, 1], [-0.5, 0.0, 0.5])
    assert scenario.belief is None


def test_speed_and_turn_rates_build_the_control_set():
    document = tables()
    document["controls"] = {"speed": 2.0, "turn_rates": [-0.1, 0.1]}
    scenario = scenario_from_tables(document)
    np.testing.assert_array_equal(scenario.controls, [[2.0, -0.1], [2.0, 0.1]])


def test_the_filter_table_sets_the_update_and_its_iterations():
    assert scenario_from_tables(tables()).filter == FilterSettings("standard", DEFAULT_ITERATIONS)
    document = tables()
    document["filter"] = {"update": "invariant", "iterations": 3}
    assert scenario_from_tables(document).filter == FilterSettings("invariant", 3)
    document["filter"] = {"update": "iterated"}
    assert scenario_from_tables(document).filter == FilterSettings("iterated", DEFAULT_ITERATIONS)


def test_with_filter_update_sets_the_table_names_the_variant_and_leaves_the_default_alone():
    scenario = scenario_from_tables(tables(), name="good")
    assert with_filter_update(scenario, "standard") is scenario  # already so: the same runs and keys
    invariant = with_filter_update(scenario, "invariant")
    assert invariant.name == "good [invariant]"
    assert invariant.filter.update == "invariant"
    assert invariant.document["filter"] == {"update": "invariant"}
    back = with_filter_update(invariant, "standard")
    assert back.filter.update == "standard"
    assert "filter" not in back.document  # the default leaves no [filter] table
    document = tables()
    document["filter"] = {"update": "iterated", "iterations": 2}
    kept = with_filter_update(scenario_from_tables(document), "standard")
    assert kept.document["filter"] == {"iterations": 2}
    with pytest.raises(ConfigurationError, match=r"--filter-update must be one of .*got 'fej'"):
        with_filter_update(scenario, "fej", field="--filter-update")


def test_belief_section_gives_the_initial_estimate():
    document = tables()
    document["belief"] = {"mean": [0.0, 0.0, 0.0, 5.0, 5.0], "cov": np.eye(5).tolist(), "landmark_ids": [0]}
    scenario = scenario_from_tables(document)
    assert scenario.belief is not None
    assert scenario.belief.landmark_ids == (0,)


def edit(path: str, value=None, *, delete: bool = False):
    def apply(document: dict) -> dict:
        document = copy.deepcopy(document)
        *parents, last = path.split(".")
        target = document
        for key in parents:
            target = target.setdefault(key, {})
        if delete:
            del target[last]
        else:
            target[last] = value
        return document

    return apply


BAD = [
    (edit("motion.noise_std", [0.1, -0.2]), r"\[motion\].*noise_std must be non-negative"),
    (edit("sensor.noise_std", [0.2]), r"\[sensor\].*noise_std must have shape"),
    (
        edit("motion.model", "tricycle"),
        r"motion.model: unknown motion model 'tricycle'; known: bicycle, odometry, unicycle",
    ),
    (edit("sensor.model", "lidar"), r"sensor.model: unknown sensor model 'lidar'; known: range_bearing"),
    (edit("motion.wheelbase", 2.0), r"\[motion\].*wheelbase.*it takes: dt, noise_std"),
    (edit("motion.name", 1.0), r"\[motion\].*argument 'name'; it takes: dt, noise_std"),
    (edit("sensor.kind", 1), r"\[sensor\].*argument 'kind'; it takes: noise_std"),
    (edit("robot.pose", [0.0, 0.0]), r"robot.pose must have shape \(3\)"),
    (edit("robot.pose", [True, False, 0.0]), r"robot.pose must be an array of numbers"),
    (edit("robot.pose", ["0.5", "0", "0"]), r"robot.pose must be an array of numbers"),
    (edit("motion.noise_std", ["0.05", 0.005]), r"\[motion\].*noise_std must be an array of numbers"),
    (edit("landmarks.positions", [[8.0, 4.0], ["inf", 9.0]]), r"landmarks.positions must be an array"),
    (edit("landmarks.positions", [[5.0, 5.0], [5.0, 5.0]]), r"landmarks.positions has repeated positions"),
    (
        edit("landmarks.positions", [[5.0, 5.0], [0.0, 0.0]]),
        r"landmarks.positions\[1\] is at the robot's start robot.pose",
    ),
    (edit("sensor.field_of_view", 7.0), r"\[sensor\].*field_of_view must be at most 6.28319"),
    (edit("robot.pose_std", [0.1, -0.1, 0.1]), r"robot.pose_std must be non-negative"),
    (edit("robot.heading", 1.0), r"unknown field robot.heading; expected: pose, pose_std"),
    (edit("landmarks.positions", [[1.0, 2.0, 3.0]]), r"landmarks.positions must have shape"),
    (edit("landmarks.positions", delete=True), r"missing field landmarks.positions"),
    (edit("controls", {"speed": 1.0, "turn_rates": []}), r"control set must not be empty"),
    (edit("controls.set", [[1.0, 0.0], [1.0, 0.0]]), r"repeated controls"),
    (edit("controls.set", [[1.0, 0.0, 2.0]]), r"controls.set must have shape \(any, 2\)"),
    (edit("controls.speed", 1.0), r"either set or speed"),
    (edit("run.steps", 0), r"run.steps must be at least 1"),
    (edit("run.steps", 10**14), r"run.steps must be at most 1_000_000"),
    (edit("sensor.noise_std", [1e-10, 0.02]), r"\[sensor\].*noise_std must be at least 1e-06"),
    (edit("sensor.noise_std", [1e8, 0.02]), r"\[sensor\].*noise_std must lie within ±1e\+06"),
    (edit("motion.noise_std", [2.0**63, 0.0]), r"\[motion\].*noise_std must lie within ±1000"),
    (edit("motion.dt", 1e300), r"\[motion\].*dt must be at most 1000"),
    (edit("controls.set", [[1e300, 0.0]]), r"controls.set must lie within ±1000"),
    (edit("controls", {"speed": 1e300, "turn_rates": [0.0]}), r"controls.speed must lie within ±1000"),
    (edit("robot.pose", [1e308, 0.0, 0.0]), r"robot.pose must lie within ±1e\+06"),
    (edit("landmarks.positions", [[5.0, 1e300]]), r"landmarks.positions must lie within ±1e\+06"),
    (
        edit("belief", {"mean": [0.0] * 3, "cov": (1e300 * np.eye(3)).tolist()}),
        r"belief.cov must lie within ±1e\+12",
    ),
    (
        edit("belief", {"mean": [0.0] * 7, "cov": np.eye(7).tolist(), "landmark_ids": [0, 0]}),
        r"belief.landmark_ids must not repeat a landmark, got \[0, 0\]",
    ),
    (edit("run.steps", 2.5), r"run.steps must be an integer"),
    (edit("run.max_distance", 0.0), r"run.max_distance must be positive"),
    (edit("run.max_distance", 1e300), r"run.max_distance must be at most"),
    (edit("run.max_distance", "far"), r"run.max_distance must be a number"),
    (edit("run.truth_noise", "yes"), r"run.truth_noise must be true or false"),
    (edit("extra.key", 1), r"unknown table \[extra\]"),
    (edit("filter.update", "kalman"), r"filter.update must be one of 'standard', 'iterated', 'invariant'"),
    (edit("filter.update", 1), r"filter.update must be one of .*got 1"),
    (edit("filter.iterations", 0), r"filter.iterations must be at least 1"),
    (edit("filter.iterations", 1000), r"filter.iterations must be at most 100"),
    (edit("filter.iterations", 2.5), r"filter.iterations must be an integer"),
    (edit("filter.jacobians", "first"), r"unknown field filter.jacobians; expected: iterations, update"),
    (
        edit("belief", {"mean": [0.0, 0.0, 0.0, 5.0], "cov": np.eye(4).tolist()}),
        r"belief.mean must have 3 entries",
    ),
    (
        lambda d: edit(
            "belief", {"mean": [0.0] * 3, "cov": [[1.0, 2.0, 0.0], [2.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}
        )(d),
        r"belief.cov must be positive semi-definite",
    ),
    (
        lambda d: edit(
            "belief", {"mean": [0.0] * 3, "cov": [[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]}
        )(d),
        r"belief.cov must be symmetric",
    ),
    (
        lambda d: edit("belief", {"mean": [0.0] * 5, "cov": np.eye(5).tolist(), "landmark_ids": [7]})(d),
        r"belief.landmark_ids must be indices",
    ),
]


@pytest.mark.parametrize(("mutate", "message"), BAD)
def test_bad_files_name_the_file_and_the_field(tmp_path, mutate, message):
    import tomli_w_free as writer  # local helper below, keeps the test free of extra deps

    path = tmp_path / "bad.toml"
    path.write_text(writer.dumps(mutate(tables())))
    with pytest.raises(ScenarioError, match=message) as caught:
        load_scenario(path)
    assert str(caught.value).startswith(str(path))


def test_invalid_toml_and_missing_files_are_clear(tmp_path):
    path = tmp_path / "broken.toml"
    path.write_text("[motion\nmodel = ")
    with pytest.raises(ScenarioError, match="not valid TOML"):
        load_scenario(path)
    with pytest.raises(ScenarioError, match=r"no such file.*built-in: .*paper-3"):
        load_scenario(tmp_path / "missing.toml")
    document = tables()
    del document["robot"]
    with pytest.raises(ScenarioError, match=r"missing table \[robot\]"):
        scenario_from_tables(document)
    with pytest.raises(ScenarioError, match=r"<string>: unknown table \[robots\]"):
        parse_scenario(GOOD.replace("[robot]", "[robots]"))


def test_builtin_files_are_packaged():
    folder = resources.files("activeslam") / "scenarios"
    assert (folder / "paper-3.toml").is_file()


MINIMAL = """
[motion]
model = "unicycle"
[sensor]
model = "range_bearing"
[robot]
pose = [0.0, 0.0, 0.0]
[landmarks]
positions = [[5.0, 5.0]]
[controls]
speed = 1.0
turn_rates = [-0.5, 0.0, 0.5]
"""


def test_a_model_option_not_given_takes_the_default_the_format_docs_state():
    """A [sensor] without noise_std measures with the declared default, which scenarios.md says."""
    from pathlib import Path

    from activeslam import get_plugin_manager
    from activeslam.registry import Registry

    scenario = parse_scenario(MINIMAL)
    registry = Registry(get_plugin_manager(autoload=False))
    options = {o.name: o for o in registry.options(registry.spec("sensor_model", "range_bearing"))}
    default = list(options["noise_std"].default)
    np.testing.assert_array_equal(np.sqrt(np.diag(scenario.sensor.noise_cov)), default)
    docs = (Path(__file__).resolve().parents[1] / "docs" / "scenarios.md").read_text(encoding="utf-8")
    assert f"measures with `noise_std = {default}`" in docs
    assert f"optional, default {default}" in docs


def test_an_empty_list_of_landmarks_is_a_world_without_any():
    scenario = parse_scenario(MINIMAL.replace("[[5.0, 5.0]]", "[]"))
    assert scenario.landmarks.shape == (0, 2)
    assert scenario.num_landmarks == 0


def test_a_folder_given_as_a_scenario_is_named_a_folder(tmp_path):
    with pytest.raises(ScenarioError, match=f"{tmp_path}: a folder, not a scenario file"):
        load_scenario(tmp_path)
