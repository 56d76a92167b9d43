"""Unknown data association: the settings and their errors, the defaults that change
nothing, clutter and missed detections from their own stream, every measurement decided
once and counted, spurious landmarks left out of the metrics, ``jcbb``'s exclusive
pairings, and a recorded run that replays through the filter."""

from __future__ import annotations

import json
from typing import Any

import numpy as np
import pytest

from activeslam import Belief, SlamEKF, get_planner, get_sensor_model, load_scenario, metrics
from activeslam.association import DROPPED, METHODS, NEW, AssociationSettings, associate
from activeslam.cli import main
from activeslam.errors import ConfigurationError, ScenarioError
from activeslam.scenario import Scenario, scenario_from_tables
from activeslam.simulate import simulate
from tolerances import EXACT_TOLERANCE

WORLD = "world-35"


def variant(base: str = WORLD, **changes: dict[str, Any]) -> Scenario:
    """Built-in ``base`` with the fields of each table in ``changes`` set (a table added if new)."""
    tables = {name: dict(table) for name, table in load_scenario(base).document.items()}
    for table, fields in changes.items():
        tables[table] = {**tables.get(table, {}), **fields}
    return scenario_from_tables(tables, name=f"{base} variant")


@pytest.mark.parametrize(
    ("table", "fields", "named"),
    [
        ("association", {"method": "magic"}, "association.method"),
        ("association", {"gate_reject": -1.0}, "association.gate_reject"),
        ("association", {"gate_augment": -0.5, "gate_reject": 0.0}, "association.gate_augment"),
        ("association", {"gate_reject": 9.0, "gate_augment": 4.0}, "association.gate_augment"),
        ("association", {"gate_probability": 1.0}, "association.gate_probability"),
        ("association", {"gate_probability": 0.0}, "association.gate_probability"),
        ("association", {"gate_reject": "4"}, "association.gate_reject"),
        ("association", {"gates": 4.0}, "association.gates"),
        ("association", {"method": "jcbb", "gate_augment": 9.0}, "jcbb's individual gate (9.21"),
        ("sensor", {"detection_probability": 1.5}, "detection_probability"),
        ("sensor", {"detection_probability": -0.1}, "detection_probability"),
        ("sensor", {"clutter_rate": -1.0}, "clutter_rate"),
        ("sensor", {"clutter_rate": float("nan")}, "clutter_rate"),
    ],
)
def test_bad_association_settings_are_one_line_errors_naming_the_field(table, fields, named) -> None:
    with pytest.raises(ScenarioError) as caught:
        variant(**{table: fields})
    message = str(caught.value)
    assert named in message
    assert "\n" not in message


def test_jcbb_s_gates_are_its_own_not_nearest_s() -> None:
    """Under ``jcbb`` ``gate_reject`` is unused: a ``gate_augment`` below it but above jcbb's
    individual gate (9.21 at 0.99 with 2 degrees of freedom) is accepted."""
    scenario = variant(association={"method": "jcbb", "gate_reject": 20.0, "gate_augment": 9.5})
    assert scenario.association.gate_augment == 9.5
    with pytest.raises(ScenarioError, match=r"association\.gate_augment must be at least gate_reject"):
        variant(association={"method": "nearest", "gate_reject": 20.0, "gate_augment": 9.5})


def test_a_run_whose_false_alarms_could_outgrow_the_map_is_refused_before_it_starts() -> None:
    """35 landmarks and 20 false alarms a step over 300 steps: up to 6055 landmarks, beyond
    the 5000 a map may hold; under ``known`` (alarms dropped) the same run is accepted."""
    cluttered = {"clutter_rate": 20.0}
    with pytest.raises(
        ConfigurationError, match=r"clutter_rate 20 over 300 steps may add 6,020 spurious"
    ) as caught:
        simulate(
            variant(association={"method": "nearest"}, sensor=cluttered), get_planner("circular"), steps=300
        )
    assert "\n" not in str(caught.value)
    run = simulate(variant(sensor=cluttered), get_planner("circular"), steps=300)
    assert run.spurious == 0


def test_clutter_needs_a_range_to_be_uniform_in() -> None:
    with pytest.raises(ConfigurationError, match="clutter_rate 2 needs max_range"):
        get_sensor_model("range_bearing", clutter_rate=2.0)


def test_known_association_and_no_clutter_written_out_change_nothing() -> None:
    plain = simulate(load_scenario(WORLD), get_planner("greedy"), steps=30, seed=3)
    written = variant(
        association={"method": "known"}, sensor={"clutter_rate": 0.0, "detection_probability": 1.0}
    )
    same = simulate(written, get_planner("greedy"), steps=30, seed=3)
    assert np.array_equal(plain.controls, same.controls)
    assert np.array_equal(plain.final_belief.cov, same.final_belief.cov)
    timing = {"scenario", "planning_seconds"}
    assert {k: v for k, v in plain.to_dict().items() if k not in timing} == {
        k: v for k, v in same.to_dict().items() if k not in timing
    }
    assert "association" not in plain.to_dict()
    assert plain.measurements == ()  # kept under known association only on request


def test_clutter_and_misses_draw_from_their_own_stream() -> None:
    """Under ``known`` association with clutter and misses, every landmark measurement
    that is received is the one the run without them received (the sensor noise is
    untouched), and the false alarms lie within the sensor's range and view."""
    plain = simulate(
        load_scenario(WORLD), get_planner("circular"), steps=25, seed=5, record_measurements=True
    )
    cluttered = variant(sensor={"clutter_rate": 2.0, "detection_probability": 0.7})
    run = simulate(cluttered, get_planner("circular"), steps=25, seed=5, record_measurements=True)
    assert len(run.measurements) == len(plain.measurements) == 26
    sensor, alarms, missed = cluttered.sensor, 0, 0
    for mine, theirs in zip(run.measurements, plain.measurements, strict=True):
        real = mine.sources >= 0
        by_source = dict(zip(theirs.sources.tolist(), theirs.z, strict=True))
        for source, z in zip(mine.sources[real].tolist(), mine.z[real], strict=True):
            assert np.array_equal(z, by_source[source])
        assert np.all(mine.decisions[~real] == DROPPED)
        false = mine.z[~real]
        assert np.all((false[:, 0] >= 0) & (false[:, 0] <= sensor.max_range))
        assert np.all(np.abs(false[:, 1]) <= 0.5 * sensor.field_of_view)
        alarms += false.shape[0]
        missed += theirs.z.shape[0] - int(real.sum())
    assert alarms > 0
    assert missed > 0


@pytest.mark.parametrize("method", ["known", "nearest", "jcbb"])
def test_every_measurement_is_decided_once_and_counted(method: str) -> None:
    """Under every method (``known`` on request) each measurement is matched, new or dropped,
    once: a landmark's first measurement is ``new`` under ``known`` too."""
    scenario = variant(
        association={"method": method}, sensor={"clutter_rate": 1.5, "detection_probability": 0.9}
    )
    run = simulate(scenario, get_planner("greedy"), steps=40, seed=2, record_measurements=True)
    counts = run.association_counts
    assert sum(counts.values()) == sum(step.z.shape[0] for step in run.measurements)
    assert counts["new"] + counts["spurious"] == len(run.final_belief.landmark_ids)
    assert (run.mapped, run.spurious) == (counts["new"], counts["spurious"])
    ids = run.final_belief.landmark_ids
    assert len(set(ids)) == len(ids)
    for step in run.measurements:
        new = step.decisions == NEW
        assert step.created.shape[0] == int(new.sum())
        # a landmark created from its own first measurement takes its true id
        for source, created in zip(step.sources[new].tolist(), step.created.tolist(), strict=True):
            assert created == source or created >= run.num_landmarks
    # the false alarms made some (the metrics below must leave them out); never from labels
    assert (counts["spurious"] > 0) == (method != "known")
    assert run.to_dict()["association"] == {"method": method, **counts}


def test_metrics_score_the_true_landmarks_and_leave_the_spurious_out() -> None:
    scenario = variant(association={"method": "nearest"}, sensor={"clutter_rate": 2.0})
    run = simulate(scenario, get_planner("greedy"), steps=30, seed=1)
    belief, truth = run.final_belief, run.landmarks
    assert run.spurious > 0
    true = [slot for slot, i in enumerate(belief.landmark_ids) if i < truth.shape[0]]
    errors = belief.landmark_means[true] - truth[[belief.landmark_ids[s] for s in true]]
    assert run.map_rmse == pytest.approx(np.sqrt(np.mean(np.sum(errors**2, axis=1))), rel=EXACT_TOLERANCE)
    assert run.world_error == pytest.approx(
        np.sum(errors**2) + 2 * run.prior_std**2 * (truth.shape[0] - len(true)), rel=EXACT_TOLERANCE
    )
    marginal = metrics.true_belief(belief, truth.shape[0])
    assert marginal.landmark_ids == tuple(belief.landmark_ids[s] for s in true)
    assert run.landmark_nees == pytest.approx(metrics.landmark_nees(marginal, truth), rel=EXACT_TOLERANCE)
    assert run.landmark_nees_dof == 2 * len(true)
    assert run.mapped_per_step[-1] == len(true)


def two_close_landmarks() -> tuple[Belief, Any, np.ndarray]:
    """A robot at the origin with two landmarks 0.6 m apart 10 m ahead, well known, and two
    measurements each between them, nearer the first."""
    sensor = get_sensor_model("range_bearing", noise_std=[0.1, 0.02])
    mean = np.array([0.0, 0.0, 0.0, 10.0, 0.3, 10.0, -0.3])
    cov = np.diag([1e-4, 1e-4, 1e-5, 1e-3, 1e-3, 1e-3, 1e-3])
    z = np.array([[10.0, 0.012], [10.02, 0.008]])
    return Belief(mean, cov, (0, 1)), sensor, z


def test_jcbb_pairs_a_landmark_once_where_nearest_matches_it_twice() -> None:
    belief, sensor, z = two_close_landmarks()
    nearest = associate(belief.mean, belief.cov, sensor, z, AssociationSettings("nearest", 9.0, 25.0))
    jcbb = associate(belief.mean, belief.cov, sensor, z, AssociationSettings("jcbb", gate_probability=0.999))
    assert nearest.tolist() == [0, 0]
    matched = [d for d in jcbb.tolist() if d >= 0]
    assert len(set(matched)) == len(matched)
    assert sorted(jcbb.tolist()) == [0, 1]


@pytest.mark.parametrize("method", ["nearest", "jcbb"])
def test_an_empty_map_makes_every_measurement_new(method: str) -> None:
    sensor = get_sensor_model("range_bearing")
    z = np.array([[3.0, 0.1], [4.0, -0.2]])
    decisions = associate(np.zeros(3), np.eye(3) * 1e-3, sensor, z, AssociationSettings(method))
    assert decisions.tolist() == [NEW, NEW]


def test_nearest_decides_each_measurement_alone() -> None:
    """The order received changes no decision of ``nearest`` (each is against the prediction)."""
    scenario = variant(association={"method": "nearest"}, sensor={"clutter_rate": 1.0})
    run = simulate(scenario, get_planner("greedy"), steps=12, seed=4)
    ekf = SlamEKF(run.final_belief, scenario.motion, scenario.sensor)
    z = np.concatenate([step.z for step in run.measurements[-3:]])
    order = np.random.default_rng(0).permutation(z.shape[0])
    settings = scenario.association
    assert np.array_equal(ekf.associate(z, settings)[order], ekf.associate(z[order], settings))


def test_a_recorded_run_replays_through_the_filter() -> None:
    """The recorded stream (measurements in order, decisions, ids created) and the controls
    are all another implementation needs: a fresh filter fed them makes the same decisions
    and ends at the same estimate."""
    scenario = variant(
        association={"method": "jcbb"}, sensor={"clutter_rate": 1.0, "detection_probability": 0.8}
    )
    run = simulate(scenario, get_planner("greedy"), steps=20, seed=6)
    record = json.loads(json.dumps(run.to_dict(measurements=True)))["measurements"]
    assert len(record) == run.controls.shape[0] + 1
    ekf = SlamEKF(
        Belief.for_robot(scenario.pose, np.diag(scenario.pose_std**2)), scenario.motion, scenario.sensor
    )
    for k, step in enumerate(record):
        if k:
            ekf.predict(run.controls[k - 1])
        z = np.array(step["z"], dtype=float).reshape(-1, 2)
        decisions = ekf.associate(z, scenario.association)
        ids = ekf.belief.landmark_ids
        named = [ids[d] if d >= 0 else {NEW: "new", DROPPED: "dropped"}[d] for d in decisions.tolist()]
        assert named == step["decisions"], f"step {k}"
        ekf.update_associated(z, decisions, step["created"])
    assert ekf.belief.landmark_ids == run.final_belief.landmark_ids
    scale = np.max(np.abs(run.final_belief.cov))
    assert np.max(np.abs(ekf.belief.cov - run.final_belief.cov)) <= EXACT_TOLERANCE * scale


def test_simulate_records_measurements_on_request(capsys) -> None:
    argv = ["simulate", WORLD, "--planner", "circular", "--steps", "3", "--json"]
    assert main([*argv, "--record-measurements"]) == 0
    record = json.loads(capsys.readouterr().out)
    assert [step["k"] for step in record["measurements"]] == [0, 1, 2, 3]
    for step in record["measurements"]:
        assert len(step["decisions"]) == len(step["z"]) == len(step["sources"])
    assert main(argv) == 0
    assert "measurements" not in json.loads(capsys.readouterr().out)
    assert main([*argv[:-1], "--record-measurements"]) == 2
    error = capsys.readouterr().err.strip().splitlines()
    assert len(error) == 1
    assert "--record-measurements" in error[0]


def test_every_method_is_a_setting() -> None:
    for method in METHODS:
        assert variant(association={"method": method}).association.method == method


def brute_force_best(found: Any, cov: np.ndarray, noise: np.ndarray, probability: float) -> tuple[int, float]:
    """The most pairings and their least joint NIS over every assignment of measurements to
    distinct individually compatible landmarks (or none), the joint NIS from the full ``H``."""
    from itertools import product

    from scipy.stats import chi2

    n, m = found.nis.shape
    single = chi2.ppf(probability, 2)
    best = (0, 0.0)
    for choice in product(range(-1, m), repeat=n):
        pairs = [(i, j) for i, j in enumerate(choice) if j >= 0]
        if len({j for _, j in pairs}) < len(pairs) or any(found.nis[i, j] >= single for i, j in pairs):
            continue
        if not pairs:
            continue
        h = np.zeros((2 * len(pairs), cov.shape[0]))
        for row, (_, j) in enumerate(pairs):
            h[2 * row : 2 * row + 2, :3] = found.h_robot[j]
            h[2 * row : 2 * row + 2, 3 + 2 * j : 5 + 2 * j] = found.h_landmark[j]
        s = h @ cov @ h.T + np.kron(np.eye(len(pairs)), noise)
        v = np.concatenate([found.v[i, j] for i, j in pairs])
        nis = float(v @ np.linalg.solve(s, v))
        if nis < chi2.ppf(probability, 2 * len(pairs)) and (
            len(pairs) > best[0] or (len(pairs) == best[0] and nis < best[1])
        ):
            best = (len(pairs), nis)
    return best


@pytest.mark.parametrize("seed", range(6))
def test_jcbb_finds_the_best_hypothesis_that_brute_force_finds(seed: int) -> None:
    """On small crowded scans (four measurements, four landmarks 0.5 m apart, one a false
    alarm), the search's best hypothesis has the most jointly compatible pairings and their
    least joint NIS, as enumerating every assignment with the full ``H P Hᵀ + R`` finds."""
    from activeslam.association import JointCompatibility, innovations

    rng = np.random.default_rng(seed)
    sensor = get_sensor_model("range_bearing", noise_std=[0.1, 0.02])
    landmarks = np.array([[8.0, 0.0], [8.0, 0.5], [8.5, 0.0], [8.5, 0.5]]) + rng.uniform(-0.1, 0.1, (4, 2))
    mean = np.r_[0.0, 0.0, 0.0, landmarks.ravel()]
    factor = rng.standard_normal((11, 11)) * 0.05
    cov = factor @ factor.T + np.diag([1e-3, 1e-3, 1e-4, *[0.01] * 8])
    truth = landmarks + rng.standard_normal((4, 2)) * 0.05
    z = sensor.observe(np.zeros(3), truth[:3]) + rng.standard_normal((3, 2)) * [0.1, 0.02]
    z = np.concatenate([z, [[8.2, 0.03]]])[rng.permutation(4)]
    found = innovations(mean, cov, sensor, z)
    search = JointCompatibility(found, cov, sensor.noise_cov, 0.99)
    hypothesis = search.best()
    pairings, nis = brute_force_best(found, cov, sensor.noise_cov, 0.99)
    assert int(np.sum(hypothesis >= 0)) == pairings
    assert pairings > 0
    assert search.best_nis == pytest.approx(nis, rel=EXACT_TOLERANCE)


@pytest.mark.parametrize(
    ("z", "decisions", "new_ids", "named"),
    [
        ([[10.0, 0.0]], [5], [], "decisions"),
        ([[10.0, 0.0]], [-3], [], "decisions"),
        ([[10.0, 0.0]], [0.5], [], "decisions"),
        ([[10.0, 0.0]], [0, 1], [], "decisions"),
        ([[10.0, 0.0]], [NEW], [], "new_ids"),
        ([[10.0, 0.0]], [NEW], [1], "new_ids"),
        ([[10.0, 0.0]], [NEW], [-2], "new_ids"),
        ([[10.0, 0.0], [9.0, 0.1]], [NEW, NEW], [7, 7], "new_ids"),
        ([[10.0, float("nan")]], [DROPPED], [], "z"),
        ([10.0, 0.0], [DROPPED], [], "z"),
    ],
)
def test_a_bad_association_handed_to_the_filter_is_refused_and_changes_nothing(z, decisions, new_ids, named):
    from activeslam.errors import ObservationError

    belief, sensor, _ = two_close_landmarks()
    ekf = SlamEKF(belief, load_scenario(WORLD).motion, sensor)
    before = ekf.belief
    with pytest.raises(ObservationError, match=named):
        ekf.update_associated(z, decisions, new_ids)
    assert ekf.belief is before


def test_the_gymnasium_environment_refuses_an_unknown_association() -> None:
    from activeslam.env import ActiveSlamEnv

    with pytest.raises(ConfigurationError, match=r"\[association\] method = 'known', got 'nearest'"):
        ActiveSlamEnv(variant(association={"method": "nearest"}))


def test_false_alarms_need_a_range_even_when_asked_for_directly() -> None:
    sensor = get_sensor_model("range_bearing")
    with pytest.raises(ConfigurationError, match="need max_range"):
        sensor.false_alarms(np.random.default_rng(0), 2)


def test_jcbbs_joint_nis_stays_exact_over_many_pairings() -> None:
    """A scan of about 30 landmarks of a correlated map: the joint NIS the search carries
    for its best hypothesis (its Cholesky factor bordered once per pairing) is the one of
    the full ``H P Hᵀ + R`` of those pairings."""
    from activeslam.association import JointCompatibility, innovations

    rng = np.random.default_rng(7)
    grid = np.stack(np.meshgrid(np.arange(10), np.arange(10)), axis=-1).reshape(-1, 2) * 4.0
    truth = grid + rng.uniform(-1.0, 1.0, grid.shape)
    pose = np.array([18.5, 18.5, 0.4])
    n = 3 + 2 * truth.shape[0]
    factor = rng.standard_normal((n, n)) * 0.02 / np.sqrt(n)
    cov = factor @ factor.T + np.diag(np.r_[0.05, 0.05, 0.002, np.full(n - 3, 0.04)])
    mean = np.r_[pose, truth.ravel()] + rng.multivariate_normal(np.zeros(n), cov)
    sensor = get_sensor_model("range_bearing", noise_std=[0.1, 0.0175], max_range=20.0, field_of_view=np.pi)
    seen = np.flatnonzero(sensor.visible(pose, truth))
    z = sensor.observe(pose, truth[seen]) + rng.standard_normal((seen.shape[0], 2)) * [0.1, 0.0175]
    found = innovations(mean, cov, sensor, z)
    search = JointCompatibility(found, cov, sensor.noise_cov, 0.99)
    search.best()
    pairs = search.best_pairs
    assert len(pairs) >= 25
    h = np.zeros((2 * len(pairs), n))
    for row, (_, j) in enumerate(pairs):
        h[2 * row : 2 * row + 2, :3] = found.h_robot[j]
        h[2 * row : 2 * row + 2, 3 + 2 * j : 5 + 2 * j] = found.h_landmark[j]
    s = h @ cov @ h.T + np.kron(np.eye(len(pairs)), sensor.noise_cov)
    v = np.concatenate([found.v[i, j] for i, j in pairs])
    assert search.best_nis == pytest.approx(float(v @ np.linalg.solve(s, v)), rel=EXACT_TOLERANCE)


@pytest.mark.parametrize("as_json", [False, True])
@pytest.mark.parametrize(
    ("table", "fields", "named"),
    [
        ("association", {"gate_reject": -1.0}, "association.gate_reject"),
        ("association", {"gate_reject": 9.0, "gate_augment": 4.0}, "association.gate_augment"),
        ("association", {"method": "oracle"}, "association.method"),
        ("sensor", {"detection_probability": 2.0}, "detection_probability"),
        ("sensor", {"clutter_rate": -0.5}, "clutter_rate"),
    ],
)
def test_bad_association_files_are_one_line_on_the_command_line(
    tmp_path, capsys, table, fields, named, as_json
):
    import tomli_w_free

    tables = {name: dict(t) for name, t in load_scenario(WORLD).document.items()}
    tables[table] = {**tables.get(table, {}), **fields}
    path = tmp_path / "world.toml"
    path.write_text(tomli_w_free.dumps(tables), encoding="utf-8")
    argv = ["simulate", str(path), "--planner", "greedy", "--steps", "2", *(["--json"] if as_json else [])]
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1
    message = json.loads(lines[0])["error"] if as_json else lines[0]
    assert named in message
