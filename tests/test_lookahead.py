"""The look-ahead engine: equal to the filter under zero innovation, exhaustive, bounded."""

from __future__ import annotations

import importlib
import itertools
import shutil
import subprocess
import sys
import tracemalloc

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from activeslam import (
    Belief,
    ConfigurationError,
    SlamEKF,
    _compiled,
    get_motion_model,
    get_objective,
    get_sensor_model,
)
from activeslam.ekf import UPDATES, FilterSettings
from activeslam.lookahead import (
    TIE_TOLERANCE,
    Children,
    LookaheadEngine,
    NumbaAlgebra,
    NumpyAlgebra,
    _Best,
    compiled_kernels,
)
from activeslam.planning import PlanningProblem
from activeslam.scenario import load_scenario, scenario_from_tables
from activeslam.simulate import initial_belief
from activeslam.testing.strategies import beliefs, control_sets, scenarios
from tolerances import EXACT_TOLERANCE

TRACE = get_objective("trace")


def zero_innovation_observations(ekf: SlamEKF) -> dict[int, np.ndarray]:
    """z = h(x̂_{k+1|k}) for the landmarks in the state seen from the predicted pose."""
    belief = ekf.belief
    landmarks = belief.landmark_means
    sensor = ekf.sensor
    z = sensor.observe(belief.robot_mean, landmarks)
    seen = sensor.visible(belief.robot_mean, landmarks)
    return {belief.landmark_ids[i]: z[i] for i in np.flatnonzero(seen)}


def relative_error(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.abs(a - b).max() / max(np.abs(b).max(), 1e-300))


@pytest.mark.parametrize("update", UPDATES)
@settings(max_examples=40)
@given(scenario=scenarios(limited_range=None, max_controls=3), data=st.data())
def test_engine_equals_the_filter_fed_zero_innovations(update, scenario, data):
    """Whichever update the filter runs (``[filter] update``): with zero innovation the
    iterated and invariant updates are the standard one, so the engine, which predicts
    with the standard EKF's Jacobians at the predicted poses and the landmark means,
    predicts the filter's covariance."""
    belief = initial_belief(scenario, seed=0)
    count = scenario.controls.shape[0]
    indices = data.draw(st.lists(st.integers(0, count - 1), min_size=1, max_size=6))
    engine = LookaheadEngine(scenario.problem, TRACE)
    ekf = SlamEKF(belief, scenario.motion, scenario.sensor, FilterSettings(update))
    for (pose, cov), index in zip(engine.rollout(belief, indices), indices, strict=True):
        ekf.predict(scenario.controls[index])
        ekf.update(zero_innovation_observations(ekf))
        np.testing.assert_allclose(pose, ekf.belief.robot_mean, rtol=0, atol=EXACT_TOLERANCE)
        assert relative_error(cov, ekf.belief.cov) <= EXACT_TOLERANCE


def test_engine_follows_a_changing_observed_set():
    """With a limited range, landmarks leave and re-enter the view along the sequence."""
    base = load_scenario("paper-7")
    document = {**base.document, "sensor": {**base.document["sensor"], "max_range": 9.0}}
    scenario = scenario_from_tables(document)
    belief = initial_belief(scenario, seed=2)
    engine = LookaheadEngine(scenario.problem, TRACE)
    indices = [0] * 6 + [6] * 6 + [3] * 6
    ekf = SlamEKF(belief, scenario.motion, scenario.sensor)
    seen_sets = set()
    for (_, cov), index in zip(engine.rollout(belief, indices), indices, strict=True):
        ekf.predict(scenario.controls[index])
        observations = zero_innovation_observations(ekf)
        seen_sets.add(frozenset(observations))
        ekf.update(observations)
        assert relative_error(cov, ekf.belief.cov) <= EXACT_TOLERANCE
    assert len(seen_sets) > 1


def brute_force(engine: LookaheadEngine, belief, horizon: int) -> tuple[tuple[int, ...], float]:
    """Every sequence of U^N rolled out one by one; ties to the lexicographic first."""
    count = engine.problem.controls.shape[0]
    best, best_value = None, np.inf
    for sequence in itertools.product(range(count), repeat=horizon):
        value = engine.evaluate(belief, sequence)
        if best is None or value < best_value - TIE_TOLERANCE * abs(best_value):
            best, best_value = sequence, value
    return best, best_value


@settings(max_examples=30)
@given(
    belief=beliefs(max_landmarks=3),
    controls=control_sets(max_size=3),
    horizon=st.integers(1, 3),
    objective=st.sampled_from(["trace", "logdet", "max_eig", "landmark_trace"]),
)
def test_exhaustive_search_equals_brute_force(belief, controls, horizon, objective):
    scenario = load_scenario("paper-3")
    problem = PlanningProblem(scenario.motion, scenario.sensor, controls)
    engine = LookaheadEngine(problem, get_objective(objective))
    found = engine.search(belief, horizon)
    sequence, value = brute_force(engine, belief, horizon)
    assert found.indices == sequence
    assert found.objective == pytest.approx(value, rel=EXACT_TOLERANCE, abs=EXACT_TOLERANCE)
    count = controls.shape[0]
    assert found.nodes == sum(count**d for d in range(1, horizon + 1))


def test_ties_go_to_the_lexicographically_first_sequence():
    """Mirror-image turns tie for a robot alone at heading 0: the lowest indices win."""
    scenario = load_scenario("paper-3")
    mirror_turns = np.array([[1.0, 0.3], [1.0, -0.3]])
    problem = PlanningProblem(scenario.motion, scenario.sensor, mirror_turns)
    alone = Belief(np.zeros(3), np.eye(3) * 0.01)
    found = LookaheadEngine(problem, TRACE).search(alone, 3)
    assert found.indices == (0, 0, 0)
    mirror_turns_reversed = PlanningProblem(scenario.motion, scenario.sensor, mirror_turns[::-1])
    assert LookaheadEngine(mirror_turns_reversed, TRACE).search(alone, 3).indices == (0, 0, 0)


def test_chunked_search_equals_one_batch():
    scenario = load_scenario("paper-7")
    belief = initial_belief(scenario)
    whole = LookaheadEngine(scenario.problem, TRACE).search(belief, 3)
    tiny = LookaheadEngine(scenario.problem, TRACE, max_memory_mb=0.01).search(belief, 3)
    assert tiny.indices == whole.indices
    assert tiny.objective == pytest.approx(whole.objective, rel=EXACT_TOLERANCE)
    assert tiny.nodes == whole.nodes


@pytest.mark.parametrize("max_memory_mb", [2.0, 8.0])
def test_a_search_stays_within_its_memory_bound(max_memory_mb):
    """paper-7, |U| = 7, N = 5 needs about 23 MB in one batch: under a smaller bound its
    subtrees come in chunks, one chunk's arrays alive at a time, and the optimum is the same."""
    scenario = load_scenario("paper-7")
    belief = initial_belief(scenario)
    whole = LookaheadEngine(scenario.problem, TRACE).search(belief, 5)
    bounded = LookaheadEngine(scenario.problem, TRACE, max_memory_mb=max_memory_mb)
    tracemalloc.start()
    try:
        found = bounded.search(belief, 5)
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert peak <= max_memory_mb * 2**20
    assert (found.indices, found.nodes) == (whole.indices, whole.nodes)
    assert found.objective == pytest.approx(whole.objective, rel=EXACT_TOLERANCE)


def test_zero_landmarks_and_bad_sequences():
    scenario = load_scenario("paper-3")
    engine = LookaheadEngine(scenario.problem, TRACE)
    alone = Belief(np.zeros(3), np.eye(3) * 1e-4)
    assert len(engine.search(alone, 2).indices) == 2
    with pytest.raises(ConfigurationError, match="row indices of U"):
        engine.rollout(alone, [5])
    with pytest.raises(ConfigurationError, match="horizon must be at least 1"):
        engine.search(alone, 0)


@settings(max_examples=30)
@given(
    belief=beliefs(max_landmarks=4),
    controls=control_sets(max_size=3),
    max_range=st.sampled_from([None, 6.0, 12.0]),
    objective=st.sampled_from(["trace", "trace_per_state", "landmark_trace", "logdet"]),
)
def test_numba_backend_equals_the_numpy_reference(belief, controls, max_range, objective):
    """Both backends give the same covariances, leaf objectives and optimum."""
    sensor = get_sensor_model("range_bearing", noise_std=[0.5, 0.03], max_range=max_range)
    problem = PlanningProblem(load_scenario("paper-3").motion, sensor, controls)
    engines = [LookaheadEngine(problem, get_objective(objective), backend=b) for b in ("numpy", "numba")]
    sequence = list(range(controls.shape[0]))
    reference, fast = (engine.rollout(belief, sequence) for engine in engines)
    for (pose_a, cov_a), (pose_b, cov_b) in zip(reference, fast, strict=True):
        np.testing.assert_array_equal(pose_a, pose_b)
        assert relative_error(cov_b, cov_a) <= EXACT_TOLERANCE
    found = [engine.search(belief, 2) for engine in engines]
    assert found[0].indices == found[1].indices
    assert found[1].objective == pytest.approx(found[0].objective, rel=EXACT_TOLERANCE, abs=EXACT_TOLERANCE)


@settings(max_examples=30)
@given(
    belief=beliefs(min_landmarks=1, max_landmarks=4),
    controls=control_sets(max_size=3),
    objective=st.sampled_from(["trace", "trace_per_state", "landmark_trace", "landmark_trace_per_state"]),
)
def test_leaf_shortcut_equals_the_objective_of_the_updated_matrix(belief, controls, objective):
    """Leaves evaluate w · diag(P⁺) without forming P⁺: it must equal f(P⁺)."""
    scenario = load_scenario("paper-3")
    problem = PlanningProblem(scenario.motion, scenario.sensor, controls)
    function = get_objective(objective)
    for backend in ("numpy", "numba"):
        engine = LookaheadEngine(problem, function, backend=backend)
        sequence = [0] * 3
        _, cov = engine.rollout(belief, sequence)[-1]
        assert engine.evaluate(belief, sequence) == pytest.approx(
            float(function(cov[None])[0]), rel=EXACT_TOLERANCE, abs=EXACT_TOLERANCE
        )


def test_an_unknown_backend_is_a_clear_error():
    with pytest.raises(ConfigurationError, match="backend must be one of numpy, numba"):
        LookaheadEngine(load_scenario("paper-3").problem, TRACE, backend="cuda")


def test_numba_is_the_default_backend_and_an_explicit_backend_wins():
    problem = load_scenario("paper-3").problem
    assert isinstance(LookaheadEngine(problem, TRACE).algebra, NumbaAlgebra)
    assert isinstance(LookaheadEngine(problem, TRACE, backend="numpy").algebra, NumpyAlgebra)


INSTALLED_BUILD = _compiled.ahead_of_time_kernels()
KERNEL_BUILDS = {
    "just in time": importlib.import_module("activeslam._kernels"),
    **({"ahead of time": INSTALLED_BUILD} if INSTALLED_BUILD else {}),
}
"""Every build of the kernels this installation has: numba's, and the one compiled at install."""


@pytest.mark.parametrize("build", KERNEL_BUILDS)
@settings(max_examples=20)
@given(belief=beliefs(max_landmarks=4), controls=control_sets(max_size=3), data=st.data())
def test_each_kernel_build_equals_the_numpy_reference(build, belief, controls, data):
    """Children's covariances, leaf objectives and the leaf objectives of whole subtrees one
    to three levels deep; the models' arrays are handed over in Fortran order, which the
    kernels' callers must make C-contiguous."""
    sensor_range = data.draw(st.sampled_from([None, 6.0]))
    sensor = get_sensor_model("range_bearing", noise_std=[0.5, 0.03], max_range=sensor_range)
    problem = PlanningProblem(load_scenario("paper-3").motion, sensor, controls)
    reference = NumpyAlgebra(problem.motion.noise_cov, sensor.noise_cov)
    compiled = NumbaAlgebra(problem.motion.noise_cov, sensor.noise_cov, kernels=KERNEL_BUILDS[build])
    count, landmarks = controls.shape[0], belief.landmark_means
    parents = np.repeat(np.arange(2), count)
    poses = np.stack([belief.robot_mean, belief.robot_mean + np.array([0.3, -0.2, 0.1])])
    covs = np.asfortranarray(np.stack([belief.cov, 1.5 * belief.cov]))
    engine = LookaheadEngine(problem, get_objective("trace"))
    kids = fortran_order(engine.children(poses, landmarks, parents, np.tile(controls, (2, 1))))
    weights = np.linspace(1.0, 2.0, belief.num_states)
    assert (
        relative_error(compiled.child_covariances(covs, kids), reference.child_covariances(covs, kids))
        <= EXACT_TOLERANCE
    )
    np.testing.assert_allclose(
        compiled.leaf_values(covs, kids, weights),
        reference.leaf_values(covs, kids, weights),
        rtol=EXACT_TOLERANCE,
    )
    for depth in (1, 2, 3):
        tree = fortran_order(engine.subtree(poses, landmarks, depth))
        np.testing.assert_allclose(
            compiled.subtree_leaf_values(covs, tree, weights, count, depth),
            reference.subtree_leaf_values(covs, tree, weights, count, depth),
            rtol=EXACT_TOLERANCE,
        )


def fortran_order(kids: Children) -> Children:
    """``kids`` with every array in Fortran order."""
    return Children(*(np.asfortranarray(value) for value in vars(kids).values()))


@pytest.mark.parametrize("build", KERNEL_BUILDS)
def test_a_nan_objective_of_a_kernel_build_is_passed_over_by_the_running_optimum(build):
    """The kernels keep NaN (their fast-math flags leave out ``nnan`` and ``ninf``): the
    leaves under a parent whose covariance holds a NaN come out NaN, and the search's
    running optimum, offered them first, takes the best of the others as though the NaN
    leaves were not there."""
    scenario = load_scenario("paper-3")
    problem, belief = scenario.problem, initial_belief(scenario, seed=0)
    count = problem.controls.shape[0]
    covs = np.stack([belief.cov, belief.cov])
    covs[0, 0, 0] = np.nan
    kids = LookaheadEngine(problem, TRACE).children(
        np.stack([belief.robot_mean, belief.robot_mean]),
        belief.landmark_means,
        np.repeat(np.arange(2), count),
        np.tile(problem.controls, (2, 1)),
    )
    compiled = NumbaAlgebra(problem.motion.noise_cov, problem.sensor.noise_cov, kernels=KERNEL_BUILDS[build])
    values = compiled.leaf_values(covs, kids, TRACE.diagonal_weights(belief.num_states))
    assert np.isnan(values[:count]).all()
    assert np.isfinite(values[count:]).all()
    leaves = np.arange(2 * count)
    best, without_nan = _Best(), _Best()
    best.offer(values, leaves)
    without_nan.offer(values[count:], leaves[count:])
    assert (best.leaf, best.value) == (without_nan.leaf, without_nan.value)
    assert best.leaf >= count


def test_a_build_of_other_kernel_source_is_never_loaded(tmp_path, monkeypatch):
    """The build is found in the package's folder (here a copy of it), by the digest of the
    source it was made from: an extension module of that name, not one on ``sys.path``."""
    name = _compiled.compiled_module_name(_compiled.KERNEL_SOURCE.read_bytes())
    installed = [p for p in _compiled.PACKAGE_FOLDER.glob(f"{name}.*") if p.suffix in (".so", ".pyd")]
    if not installed:
        pytest.skip("no ahead-of-time build installed")
    folder = tmp_path / "package"
    folder.mkdir()
    shutil.copyfile(installed[0], folder / installed[0].name)
    (tmp_path / f"{name}.py").write_text("BUILT_FROM = 1\n", encoding="utf-8")
    monkeypatch.syspath_prepend(str(tmp_path))
    assert _compiled.ahead_of_time_kernels(tmp_path) is None  # a .py of that name is no build
    found = _compiled.ahead_of_time_kernels(folder)
    assert found is not None
    del sys.modules[found.__name__]  # a module of this test only
    assert callable(found.leaf_values)
    source = tmp_path / "_kernels.py"
    source.write_text("# kernels, version 2\n", encoding="utf-8")
    monkeypatch.setattr(_compiled, "KERNEL_SOURCE", source)
    assert _compiled.ahead_of_time_kernels(folder) is None
    assert "is of another version of _kernels.py" in _compiled.why_just_in_time(folder)


@pytest.mark.process
def test_a_fresh_process_starts_numba_only_without_an_ahead_of_time_build():
    """With the install's build, a first decision needs no numba (nor its start-up)."""
    decision = (
        "import sys; from activeslam import get_objective, load_scenario; "
        "from activeslam.lookahead import LookaheadEngine; from activeslam.simulate import initial_belief; "
        "scenario = load_scenario('paper-7'); "
        "LookaheadEngine(scenario.problem, get_objective('trace')).search(initial_belief(scenario), 2); "
        "print('numba' in sys.modules)"
    )
    done = subprocess.run([sys.executable, "-c", decision], capture_output=True, text=True, check=True)
    assert done.stdout.split() == [str(INSTALLED_BUILD is None)]
    assert (compiled_kernels() is INSTALLED_BUILD) == (INSTALLED_BUILD is not None)


@pytest.mark.parametrize("backend", ["numpy", "numba"])
def test_a_predicted_pose_on_an_unseen_landmark_is_no_error(backend):
    """Heading π, one metre back to a landmark straight behind: the first step lands on it,
    where the range-bearing Jacobian is undefined. The sensor does not see a landmark at
    distance 0, so the search goes on as if it were out of view."""
    scenario = load_scenario("paper-3")
    landmark = np.array([-1.0, 0.0]) + np.array([0.0, np.sin(np.pi)])
    belief = Belief(np.array([0.0, 0.0, np.pi, *landmark]), np.eye(5), (0,))
    problem = PlanningProblem(get_motion_model("unicycle", dt=1.0), scenario.sensor, [[1.0, 0.0], [1.0, 0.5]])
    engine = LookaheadEngine(problem, TRACE, backend=backend)
    assert np.isfinite(engine.search(belief, 2).objective)
    on_it = [engine.evaluate(belief, sequence) for sequence in ([0], [0, 0], [0, 1])]
    reference = LookaheadEngine(problem, TRACE, backend="numpy")
    assert np.all(np.isfinite(on_it))  # the sequences through the landmark, scored, not dropped
    assert on_it == pytest.approx(
        [reference.evaluate(belief, s) for s in ([0], [0, 0], [0, 1])], rel=EXACT_TOLERANCE
    )
