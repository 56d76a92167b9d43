"""The conformance kit catches what it claims to: one deliberately broken component per check.

Each broken component below is a plausible plugin bug. For every check of the kit there is
one here that the check must fail, under any seed, with a message that names the component,
the check and a counter-example. The rest tests the runners: capabilities, known failures
as data, the registry names are looked up in, the example database, and the pytest
parametrisation.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import Phase, settings
from hypothesis.database import InMemoryExampleDatabase

from activeslam import (
    ConfigurationError,
    ObjectiveSpec,
    PlannerCapabilities,
    PlannerSpec,
    PlanResult,
    Registry,
    get_objective,
    get_planner,
    get_plugin_manager,
    hookimpl,
)
from activeslam.lookahead import LookaheadEngine
from activeslam.models import wrap_angle
from activeslam.options import integer
from activeslam.registry import default_registry
from activeslam.testing import (
    CheckOutcome,
    ConformanceError,
    check_motion_model,
    check_objective,
    check_planner,
    check_sensor_model,
    checks_for,
    parametrize_with_checks,
    registered_checks,
)
from activeslam.testing import conformance as kit
from activeslam_plugins.models import RangeBearing, Unicycle

FEW = 25
"""Examples per check: a broken component fails on almost every case, so few are needed."""


def result(problem, indices, objective=None):
    return PlanResult.from_indices(problem, tuple(indices), objective=objective, nodes=0, seconds=0.0)


# --------------------------------------------------------------------------------------
# Broken planners


class Miscounted:
    """Reports two planned indices for a one-control sequence."""

    name = "miscounted"

    def plan(self, belief, steps_left, problem):
        integer("steps_left", steps_left, minimum=1)
        return PlanResult(problem.controls[0].copy(), problem.controls[:1].copy(), (0, 0), None, 0, 0.0)


class Blended:
    """Applies the mean of U, which is not one of its controls."""

    name = "blended"

    def plan(self, belief, steps_left, problem):
        integer("steps_left", steps_left, minimum=1)
        mean = problem.controls.mean(axis=0)
        return PlanResult(mean, mean[None], (0,), None, 0, 0.0)


class Regularising:
    """Adds a little to the belief's diagonal in place before planning."""

    name = "regularising"

    def plan(self, belief, steps_left, problem):
        integer("steps_left", steps_left, minimum=1)
        cov = belief.cov
        cov.setflags(write=True)
        cov += 1e-9 * np.eye(cov.shape[0])
        return result(problem, [0])


class RoundRobin:
    """Cycles through U with a counter shared by every instance."""

    name = "round_robin"
    calls = 0

    def plan(self, belief, steps_left, problem):
        integer("steps_left", steps_left, minimum=1)
        RoundRobin.calls += 1
        return result(problem, [RoundRobin.calls % problem.controls.shape[0]])


class KeepsItsPlan:
    """Remembers the row of U it chose at its first decision and applies it ever after, with
    no ``start`` to drop it: per-run state of the kind the old ``adaptive(keep_plan=true)``
    kept, an index of one U applied to another (or stale on the same one)."""

    name = "keeps_its_plan"

    def __init__(self):
        self.kept = None

    def plan(self, belief, steps_left, problem):
        integer("steps_left", steps_left, minimum=1)
        if self.kept is None:
            self.kept = problem.controls.shape[0] - 1
        return result(problem, [self.kept])


class OwnDice:
    """Declares itself stochastic and takes a stream, but draws from a sequence of its own
    (a counter shared by every instance: with two or more controls, no two calls agree)."""

    name = "own_dice"
    calls = 0

    def use_rng(self, rng):
        self.rng = rng

    def plan(self, belief, steps_left, problem):
        integer("steps_left", steps_left, minimum=1)
        OwnDice.calls += 1
        return result(problem, [OwnDice.calls % problem.controls.shape[0]])


class StaleObjective:
    """Searches the whole horizon but reports the objective after the first step."""

    name = "stale_objective"

    def __init__(self):
        self.objective = get_objective("trace")

    def plan(self, belief, steps_left, problem):
        steps_left = integer("steps_left", steps_left, minimum=1)
        engine = LookaheadEngine(problem, self.objective)
        found = engine.search(belief, steps_left)
        return result(problem, found.indices, objective=engine.evaluate(belief, found.indices[:1]))


class NearestLandmark:
    """Turns by the slot of the nearest landmark: assumes there is one."""

    name = "nearest_landmark"

    def plan(self, belief, steps_left, problem):
        integer("steps_left", steps_left, minimum=1)
        distances = np.linalg.norm(belief.landmark_means - belief.robot_mean[:2], axis=1)
        return result(problem, [int(np.argmin(distances)) % problem.controls.shape[0]])


class RunnerUp:
    """Takes the second straightest control: assumes U has two."""

    name = "runner_up"

    def plan(self, belief, steps_left, problem):
        integer("steps_left", steps_left, minimum=1)
        order = np.argsort(np.abs(problem.controls[:, 1]), kind="stable")
        return result(problem, [int(order[1])])


class Discounted:
    """Weighs the future by 1 / (steps_left − 1): breaks on the last step."""

    name = "discounted"

    def plan(self, belief, steps_left, problem):
        steps_left = integer("steps_left", steps_left, minimum=1)
        weight = 1 / (steps_left - 1)
        return result(problem, [int(weight) % problem.controls.shape[0]])


class Overshoot:
    """A continuous planner that extrapolates past U's first control by the box's width:
    always outside the box."""

    name = "overshoot"

    def plan(self, belief, steps_left, problem):
        integer("steps_left", steps_left, minimum=1)
        control = problem.controls[0] + (problem.upper - problem.lower) + 0.1
        return PlanResult(control, control[None], None, None, 0, 0.0)


class Lenient:
    """Never looks at steps_left, so nonsense is accepted silently."""

    name = "lenient"

    def plan(self, belief, steps_left, problem):
        return result(problem, [0])


# --------------------------------------------------------------------------------------
# Broken motion models


class LopsidedNoise(Unicycle):
    """Σ with a cross term on one side only."""

    name = "lopsided_noise"

    @property
    def noise_cov(self):
        return np.array([[0.01, 0.001], [0.0, 0.0025]])


class Unwrapped(Unicycle):
    """Forgets to wrap the heading."""

    name = "unwrapped"

    def step(self, pose, control, noise=None):
        u = np.asarray(control, dtype=float) + (0.0 if noise is None else noise)
        moved = super().step(pose, control, noise)
        moved[..., 2] = np.asarray(pose)[..., 2] + u[..., 1] * self.dt
        return moved


class SignSlip(Unicycle):
    """F1 with the wrong sign on ∂x/∂φ."""

    name = "sign_slip"

    def jacobians(self, pose, control):
        f1, f2 = super().jacobians(pose, control)
        f1[..., 0, 2] *= -1.0
        return f1, f2


class FirstPoseOnly(Unicycle):
    """Written for one pose: a batch gets its first element's step everywhere."""

    name = "first_pose_only"

    def step(self, pose, control, noise=None):
        pose, control = np.asarray(pose, dtype=float), np.asarray(control, dtype=float)
        first_noise = None if noise is None else np.asarray(noise).reshape(-1, self.noise_dim)[0]
        moved = super().step(pose.reshape(-1, 3)[0], control.reshape(-1, 2)[0], first_noise)
        return np.broadcast_to(moved, np.broadcast_shapes(pose.shape, (3,))).copy()


# --------------------------------------------------------------------------------------
# Broken sensor models


class IndefiniteNoise(RangeBearing):
    """R with a correlation larger than the variances allow."""

    name = "indefinite_noise"

    @property
    def noise_cov(self):
        return np.array([[0.04, 0.1], [0.1, 0.0004]])


class HeadingSign(RangeBearing):
    """∂θ/∂φ = +1 instead of −1."""

    name = "heading_sign"

    def jacobians(self, pose, landmarks):
        h_robot, h_landmark = super().jacobians(pose, landmarks)
        h_robot[..., 1, 2] = 1.0
        return h_robot, h_landmark


class InverseSign(RangeBearing):
    """∂g/∂θ with the wrong sign."""

    name = "inverse_sign"

    def inverse_jacobians(self, pose, z):
        g_robot, g_z = super().inverse_jacobians(pose, z)
        g_z[..., :, 1] *= -1.0
        return g_robot, g_z


class FirstPoseVisibility(RangeBearing):
    """Visibility from the first pose of a batch only."""

    name = "first_pose_visibility"

    def visible(self, pose, landmarks):
        return super().visible(np.asarray(pose).reshape(-1, 3)[0], landmarks)


class MirroredInverse(RangeBearing):
    """Inverse observation at φ − θ instead of φ + θ."""

    name = "mirrored_inverse"

    def inverse(self, pose, z):
        mirrored = np.array(z, dtype=float)
        mirrored[..., 1] = -mirrored[..., 1]
        return super().inverse(pose, mirrored)


class SaturatingRange(RangeBearing):
    """Readings saturate at 95 % of max_range, as a cheap lidar's do: a far landmark's inverse
    observation lands in range."""

    name = "saturating_range"

    def observe(self, pose, landmarks):
        z = super().observe(pose, landmarks)
        z[..., 0] = np.minimum(z[..., 0], 0.95 * self.max_range)
        return z

    def visible(self, pose, landmarks):
        distance = np.linalg.norm(
            np.asarray(landmarks) - np.asarray(pose)[..., None, :2], axis=-1
        )  # the true distance, not the saturated range
        return distance <= self.max_range


# --------------------------------------------------------------------------------------
# Broken objectives


def summed(covs):
    """One number for the whole batch."""
    return np.trace(covs, axis1=-2, axis2=-1).sum()


def normalised(covs):
    """Trace relative to the batch's largest: depends on the rest of the batch."""
    traces = np.trace(covs, axis1=-2, axis2=-1)
    return traces / traces.max()


def information(covs):
    """trace(P⁻¹): the information, which falls as P grows."""
    return np.trace(np.linalg.inv(covs), axis1=-2, axis2=-1)


class UnscaledPerState:
    """trace(P)/M whose diagonal weights forget the 1/M: the engine's fast path would
    minimise trace(P) instead."""

    name = "unscaled_per_state"

    def __call__(self, covs):
        return np.trace(covs, axis1=-2, axis2=-1) / covs.shape[-1]

    def diagonal_weights(self, num_states):
        return np.ones(num_states)


LOOKS_AHEAD = PlannerCapabilities(looks_ahead=True)

BROKEN = {
    "check_plan_result_shapes": PlannerSpec("miscounted", Miscounted, "reports too many indices"),
    "check_control_in_u": PlannerSpec("blended", Blended, "applies the mean of U"),
    "check_control_in_box": PlannerSpec(
        "overshoot", Overshoot, "leaves the box", PlannerCapabilities(discrete=False)
    ),
    "check_inputs_not_mutated": PlannerSpec("regularising", Regularising, "edits the belief in place"),
    "check_same_input_same_plan": PlannerSpec("round_robin", RoundRobin, "shares a counter"),
    "check_same_stream_same_plan": PlannerSpec(
        "own_dice", OwnDice, "ignores its stream", PlannerCapabilities(stochastic=True)
    ),
    "check_objective_matches_rollout": PlannerSpec(
        "stale_objective", StaleObjective, "reports the first step's objective", LOOKS_AHEAD
    ),
    "check_zero_landmarks": NearestLandmark(),
    "check_single_control": RunnerUp(),
    "check_every_horizon": Discounted(),
    "check_invalid_input_raises": Lenient(),
    "check_one_instance_two_problems": PlannerSpec("keeps_its_plan", KeepsItsPlan, "never forgets"),
    "check_motion_noise_cov_symmetric_psd": LopsidedNoise(),
    "check_motion_step_conventions": Unwrapped(),
    "check_motion_jacobians_match_finite_differences": SignSlip(dt=0.7),
    "check_motion_batch_matches_single": FirstPoseOnly(),
    "check_sensor_noise_cov_symmetric_psd": IndefiniteNoise(),
    "check_sensor_jacobians_match_finite_differences": HeadingSign(),
    "check_inverse_jacobians_match_finite_differences": InverseSign(),
    "check_sensor_batch_matches_single": FirstPoseVisibility(max_range=8.0),
    "check_inverse_observation_round_trip": MirroredInverse(),
    "check_visibility_consistent_with_inverse": SaturatingRange(max_range=6.0),
    "check_objective_shapes": ObjectiveSpec("summed", lambda: summed, "one number per batch"),
    "check_objective_batch_matches_single": ObjectiveSpec(
        "normalised", lambda: normalised, "relative to the batch"
    ),
    "check_objective_loewner_monotone": ObjectiveSpec("information", lambda: information, "trace(P⁻¹)"),
    "check_objective_diagonal_weights": ObjectiveSpec(
        "unscaled_per_state", UnscaledPerState, "weights without 1/M"
    ),
}
"""Each check of the kit, and a broken component it must catch."""


def test_every_check_has_a_broken_component():
    assert set(BROKEN) == {check.name for check in registered_checks()}


def test_each_check_and_runner_is_in_the_module_of_its_kind():
    """The kit is one module per kind: a planner check is defined in ``conformance.planners``
    beside :func:`check_planner`, and so on; each public name is importable from the package."""
    runners = {
        "planner": check_planner,
        "motion_model": check_motion_model,
        "sensor_model": check_sensor_model,
        "objective": check_objective,
    }
    for check in registered_checks():
        module = f"activeslam.testing.conformance.{check.kind}s"
        assert check.function.__module__ == module, check.name
        assert runners[check.kind].__module__ == module
        assert getattr(kit, check.name) is check.function


@pytest.mark.parametrize(("check_name", "broken"), BROKEN.items(), ids=list(BROKEN))
def test_each_check_catches_its_broken_component(check_name, broken):
    check = next(c for c in registered_checks() if c.name == check_name)
    assert check in checks_for(broken), "the broken component's capabilities must select the check"
    with pytest.raises(ConformanceError) as caught:
        check.function(broken, max_examples=FEW)
    error = caught.value
    label = f"{check.kind.replace('_', ' ')} {broken.name!r}"
    assert error.checks == (check_name,)
    assert error.component == label
    text = str(error)
    assert text.startswith(f"{label} fails {check_name}: ")
    assert "\ncounter-example:\n" in text
    assert error.counterexample


SEEDS = range(5)
"""Seeds under which every broken component must be caught with :data:`AT_LEAST` examples."""

AT_LEAST = 10
"""The fewest examples per check with which the kit must catch every broken component."""


@pytest.mark.parametrize("seed", SEEDS)
@pytest.mark.parametrize(("check_name", "broken"), BROKEN.items(), ids=list(BROKEN))
def test_each_broken_component_is_caught_under_every_seed(check_name, broken, seed):
    """Not by luck: with any seed and as few as ten examples (the edge cases run first)."""
    check = next(c for c in registered_checks() if c.name == check_name)
    with pytest.raises(ConformanceError) as caught:
        check.function(broken, max_examples=AT_LEAST, seed=seed)
    assert caught.value.checks == (check_name,)


@pytest.fixture
def edge_cases_only():
    """The active hypothesis profile with only the explicit phase: the kit's edge cases run,
    nothing is drawn."""
    previous = settings.get_current_profile_name()
    settings.register_profile("edge-cases-only", settings.get_profile(previous), phases=[Phase.explicit])
    settings.load_profile("edge-cases-only")
    yield
    settings.load_profile(previous)


@pytest.mark.parametrize(("check_name", "broken"), BROKEN.items(), ids=list(BROKEN))
def test_the_edge_cases_alone_catch_each_broken_component(check_name, broken, edge_cases_only):
    """What makes the catch independent of the seed: no drawn case is needed."""
    check = next(c for c in registered_checks() if c.name == check_name)
    with pytest.raises(ConformanceError) as caught:
        check.function(broken)
    assert caught.value.checks == (check_name,)


def failure(check, component, **options):
    with pytest.raises(ConformanceError) as caught:
        check(component, max_examples=FEW, **options)
    return caught.value


def test_counter_examples_show_the_cause():
    """The smallest case shows what breaks: no landmark, one control, the last step."""
    assert "belief.landmark_ids = ()" in failure(kit.check_zero_landmarks, NearestLandmark()).counterexample
    single = failure(kit.check_single_control, RunnerUp())
    assert "IndexError" in single.message
    assert "with steps_left=1" in failure(kit.check_every_horizon, Discounted()).message
    lenient = failure(kit.check_invalid_input_raises, Lenient())
    assert "steps_left=0 was accepted" in lenient.message
    mutated = failure(kit.check_inputs_not_mutated, Regularising())
    assert "changed belief.cov" in mutated.message
    noise = failure(kit.check_motion_noise_cov_symmetric_psd, LopsidedNoise())
    assert "not symmetric" in noise.message
    assert "noise_cov = [[0.01, 0.001], [0.0, 0.0025]]" in noise.counterexample


def test_a_continuous_planner_leaves_sequence_indices_none():
    """Rows of U are not asked of a planner with discrete=False, and indices it gives anyway
    are refused: they would describe a sequence that is not rows of U."""

    class Indexed(Overshoot):
        name = "indexed"

        def plan(self, belief, steps_left, problem):
            integer("steps_left", steps_left, minimum=1)
            control = 0.5 * (problem.lower + problem.upper)
            return PlanResult(control, control[None], (0,), None, 0, 0.0)

    spec = PlannerSpec("indexed", Indexed, "indexes a continuous plan", PlannerCapabilities(discrete=False))
    error = failure(kit.check_plan_result_shapes, spec)
    assert "must leave it None" in error.message


def test_each_broken_planner_passes_the_checks_it_does_not_target():
    """The checks are specific: a planner that only mishandles steps_left fails only that."""
    outcomes = check_planner(
        Lenient(),
        expected_failed_checks={"check_invalid_input_raises": "ignores steps_left"},
        max_examples=FEW,
    )
    statuses = {o.check: o.status for o in outcomes}
    assert statuses.pop("check_invalid_input_raises") == "expected failure"
    assert set(statuses.values()) == {"passed"}


# --------------------------------------------------------------------------------------
# The runners


def test_check_planner_reports_every_check_that_applies():
    spec = default_registry().spec("planner", "greedy")
    outcomes = check_planner(spec, max_examples=5)
    assert [o.check for o in outcomes] == [c.name for c in checks_for(spec)]
    assert all(o == CheckOutcome(o.check, "passed") for o in outcomes)


def test_checks_are_chosen_by_capabilities():
    def names(capabilities):
        return {c.name for c in checks_for(PlannerSpec("p", Lenient, "p", capabilities))}

    everything = {c.name for c in registered_checks("planner")}
    stochastic_only = {"check_same_stream_same_plan"}
    continuous_only = {"check_control_in_box"}
    assert names(PlannerCapabilities(looks_ahead=True)) == everything - stochastic_only - continuous_only
    assert names(PlannerCapabilities()) == everything - {
        "check_objective_matches_rollout",
        *stochastic_only,
        *continuous_only,
    }
    continuous = names(PlannerCapabilities(discrete=False))
    assert "check_control_in_box" in continuous
    assert "check_control_in_u" not in continuous
    assert "check_same_input_same_plan" not in names(PlannerCapabilities(stochastic=True))
    assert "check_same_stream_same_plan" in names(PlannerCapabilities(stochastic=True))


def test_an_instance_takes_its_capabilities_from_itself_or_its_registered_spec():
    assert "check_objective_matches_rollout" in {c.name for c in checks_for(get_planner("mpc"))}

    class Declares(Lenient):
        capabilities = PlannerCapabilities(stochastic=True)

    assert "check_same_input_same_plan" not in {c.name for c in checks_for(Declares())}

    class Impostor(Lenient):
        name = "mpc"  # a registered name, but not the registered factory

    assert "check_objective_matches_rollout" not in {c.name for c in checks_for(Impostor())}


def test_several_failures_are_reported_together():
    with pytest.raises(ConformanceError) as caught:
        check_planner(Discounted(), max_examples=FEW)
    error = caught.value
    assert {"check_every_horizon", "check_plan_result_shapes"} <= set(error.checks)
    assert "planner 'discounted' fails check_plan_result_shapes" in str(error)
    assert "ZeroDivisionError" in str(error)


def test_a_known_failure_that_passes_is_an_error():
    with pytest.raises(ConformanceError, match=r"check_control_in_u passed, but expected_failed_checks says"):
        check_planner(
            default_registry().spec("planner", "circular"),
            expected_failed_checks={"check_control_in_u": "it was broken once"},
            max_examples=5,
        )


@pytest.mark.parametrize(
    ("expected", "message"),
    [
        ({"check_nonsense": "why"}, r"names \['check_nonsense'\], which are not checks of planner 'lenient'"),
        ({"check_objective_matches_rollout": "why"}, r"not checks of planner 'lenient'.*check_control_in_u"),
        ({"check_control_in_u": ""}, r"expected_failed_checks\['check_control_in_u'\] must give the reason"),
        (["check_control_in_u"], "must map check names to reasons"),
    ],
)
def test_bad_expected_failures_are_clear(expected, message):
    with pytest.raises(ConfigurationError, match=message):
        check_planner(Lenient(), expected_failed_checks=expected, max_examples=5)


def test_wrong_kinds_and_non_components_are_refused():
    with pytest.raises(TypeError, match="needs a planner, got sensor model 'range_bearing'"):
        check_planner(RangeBearing())
    with pytest.raises(TypeError, match="a component must be a spec"):
        check_sensor_model(42)
    with pytest.raises(TypeError, match="needs a motion model, got objective 'trace'"):
        check_motion_model(get_objective("trace"))
    with pytest.raises(ConfigurationError, match="max_examples must be at least 1"):
        check_objective(get_objective("trace"), max_examples=0)
    with pytest.raises(ConfigurationError, match="unknown component kind 'robot'"):
        registered_checks("robot")


def test_a_plain_function_is_checked_as_an_objective():
    outcomes = check_objective(
        information, expected_failed_checks={"check_objective_loewner_monotone": "falls as P grows"}
    )
    assert {o.check: o.status for o in outcomes} == {
        "check_objective_shapes": "passed",
        "check_objective_batch_matches_single": "passed",
        "check_objective_loewner_monotone": "expected failure",
    }


def test_a_spec_that_needs_options_says_so():
    class NeedsWidth(Lenient):
        def __init__(self, width):
            self.width = width

    with pytest.raises(ConformanceError, match=r"fails construction: building it with no options raised"):
        kit.check_control_in_u(PlannerSpec("needs_width", NeedsWidth, "needs an option"))


def test_a_nondeterministic_failure_is_reported_as_such():
    class Sometimes(Lenient):
        """Fails on every other call, whatever the input."""

        name = "sometimes"
        calls = 0

        def plan(self, belief, steps_left, problem):
            Sometimes.calls += 1
            if Sometimes.calls % 2:
                raise RuntimeError("odd call")
            return super().plan(belief, steps_left, problem)

    with pytest.raises(ConformanceError, match=r"planner 'sometimes' fails check_control_in_u"):
        kit.check_control_in_u(Sometimes(), max_examples=FEW)


@pytest.mark.process
def test_the_kit_does_not_import_pytest_until_asked():
    import subprocess
    import sys

    code = "import sys, activeslam.testing; assert 'pytest' not in sys.modules, 'pytest was imported'"
    subprocess.run([sys.executable, "-c", code], check=True)


# --------------------------------------------------------------------------------------
# parametrize_with_checks


def params_of(mark):
    assert mark.args[0] == ("component", "check")
    return mark.args[1]


def test_parametrize_gives_one_readable_test_per_component_and_check():
    greedy = default_registry().spec("planner", "greedy")
    params = params_of(parametrize_with_checks([greedy, get_planner("greedy"), get_objective("trace")]))
    ids = [p.id for p in params]
    planner_checks = [c.name for c in checks_for(greedy)]
    assert ids == (
        [f"planner-greedy-{name}" for name in planner_checks]
        + [f"planner-greedy#2-{name}" for name in planner_checks]
        + [f"objective-trace-{c.name}" for c in registered_checks("objective")]
    )
    assert all(not p.marks for p in params)
    component, check = params[0].values
    assert component is greedy
    assert check is kit.check_plan_result_shapes


def test_parametrize_marks_known_failures_strictly():
    expected = {"check_invalid_input_raises": "ignores steps_left"}
    params = params_of(parametrize_with_checks([Lenient()], expected_failed_checks=expected, max_examples=3))
    marked = [p for p in params if p.marks]
    assert [p.id for p in marked] == ["planner-lenient-check_invalid_input_raises"]
    (mark,) = marked[0].marks
    assert mark.name == "xfail"
    assert mark.kwargs == {"reason": "ignores steps_left", "raises": ConformanceError, "strict": True}
    _, check = marked[0].values
    assert check.keywords == {"max_examples": 3}


def test_parametrize_takes_known_failures_per_component():
    def known(component):
        return {"check_invalid_input_raises": "ignores steps_left"} if component.name == "lenient" else None

    params = params_of(
        parametrize_with_checks([Lenient(), get_planner("greedy")], expected_failed_checks=known)
    )
    assert [p.id for p in params if p.marks] == ["planner-lenient-check_invalid_input_raises"]
    with pytest.raises(ConfigurationError, match="check_nonsense"):
        parametrize_with_checks([Lenient()], expected_failed_checks={"check_nonsense": "x"})


@parametrize_with_checks(
    [Lenient()], expected_failed_checks={"check_invalid_input_raises": "ignores steps_left"}, max_examples=FEW
)
def test_parametrize_runs_in_pytest(component, check):
    """The kit's own decorator at work: the known failure is a strict xfail, the rest pass."""
    check(component)


# --------------------------------------------------------------------------------------
# What the rollout check compares with, and where names are looked up


class Unstated:
    """Minimises log det(P) but does not say so: it has no objective attribute."""

    name = "unstated"
    capabilities = LOOKS_AHEAD

    def plan(self, belief, steps_left, problem):
        steps_left = integer("steps_left", steps_left, minimum=1)
        found = LookaheadEngine(problem, get_objective("logdet")).search(belief, steps_left)
        return result(problem, found.indices, objective=found.objective)


def test_the_rollout_check_says_which_objective_it_assumed():
    assumed = failure(kit.check_objective_matches_rollout, Unstated())
    assert "the engine's rollout with objective 'trace', assumed because the planner has no objective" in (
        assumed.message
    )
    stale = failure(kit.check_objective_matches_rollout, StaleObjective())
    assert "the engine's rollout with objective 'trace', the planner's objective gives" in stale.message


class DoubledTrace:
    """2 trace(P): an objective only the custom registry below knows."""

    name = "doubled_trace"

    def __call__(self, covs):
        return 2.0 * np.trace(covs, axis1=-2, axis2=-1)


class Thorough:
    """Searches the whole horizon for an objective it names: one of the custom registry's."""

    name = "thorough"
    objective = "doubled_trace"

    def plan(self, belief, steps_left, problem):
        steps_left = integer("steps_left", steps_left, minimum=1)
        found = LookaheadEngine(problem, DoubledTrace()).search(belief, steps_left)
        return result(problem, found.indices, objective=found.objective)


class CustomPlugin:
    @hookimpl
    def activeslam_register_planners(self):
        return [PlannerSpec("thorough", Thorough, "exhaustive, for doubled_trace", LOOKS_AHEAD)]

    @hookimpl
    def activeslam_register_objectives(self):
        return [ObjectiveSpec("doubled_trace", DoubledTrace, "2 trace(P)")]


@pytest.fixture
def custom_registry():
    manager = get_plugin_manager(autoload=False)
    manager.register(CustomPlugin(), name="custom")
    return Registry(manager)


def test_the_kit_looks_names_up_in_the_registry_it_is_given(custom_registry):
    rollout = "check_objective_matches_rollout"
    assert rollout not in {c.name for c in checks_for(Thorough())}
    assert rollout in {c.name for c in checks_for(Thorough(), registry=custom_registry)}
    outcomes = check_planner(Thorough(), registry=custom_registry, max_examples=5)
    assert {o.check: o.status for o in outcomes}[rollout] == "passed"
    unknown = failure(kit.check_objective_matches_rollout, Thorough())
    assert "unknown objective 'doubled_trace'" in unknown.message


def test_parametrize_passes_the_registry_to_the_planner_checks(custom_registry):
    params = params_of(parametrize_with_checks([Thorough(), DoubledTrace()], registry=custom_registry))
    planner_checks = {p.id: p.values[1] for p in params if p.id.startswith("planner-")}
    assert "planner-thorough-check_objective_matches_rollout" in planner_checks
    assert all(check.keywords == {"registry": custom_registry} for check in planner_checks.values())
    assert all(not hasattr(p.values[1], "keywords") for p in params if p.id.startswith("objective-"))


# --------------------------------------------------------------------------------------
# The optional diagonal_weights


class ShortWeights(UnscaledPerState):
    """Weights for the landmark block alone: one per landmark state, none for the robot."""

    name = "short_weights"

    def diagonal_weights(self, num_states):
        return np.full(num_states - 3, 1.0 / num_states)


def test_diagonal_weights_of_the_wrong_length_are_caught():
    short = failure(kit.check_objective_diagonal_weights, ShortWeights())
    assert "diagonal_weights(3) has shape (0,), expected (3,)" in short.message


def test_the_diagonal_weights_check_applies_to_objectives_that_have_them():
    def names(objective):
        return {c.name for c in checks_for(objective)}

    assert "check_objective_diagonal_weights" in names(get_objective("landmark_trace"))
    assert "check_objective_diagonal_weights" in names(get_objective("logdet"))  # has it, gives None
    assert "check_objective_diagonal_weights" not in names(BROKEN["check_objective_loewner_monotone"])
    assert "check_objective_diagonal_weights" not in names(DoubledTrace())


# --------------------------------------------------------------------------------------
# The example database


class OffEdge(Unicycle):
    """Fails at every x but 1, where the kit's edge cases are: only drawn cases find it, and
    only those go into a database."""

    name = "off_edge"

    def step(self, pose, control, noise=None):
        if np.any(np.asarray(pose)[..., 0] != 1.0):
            raise RuntimeError("too far out")
        return super().step(pose, control, noise)


def test_the_kit_keeps_failing_cases_only_in_a_database_it_is_given():
    database = InMemoryExampleDatabase()
    failure(kit.check_motion_step_conventions, OffEdge(), database=database)
    assert database.data, "the shrunk failing case is saved"
    with pytest.raises(ConfigurationError, match="database must be a hypothesis ExampleDatabase"):
        check_objective(get_objective("trace"), database=".hypothesis")
    with pytest.raises(ConfigurationError, match="seed must be at least 0"):
        check_objective(get_objective("trace"), seed=-1)


@pytest.mark.process
def test_a_plain_script_running_the_kit_writes_nothing_into_the_working_directory(tmp_path):
    import os
    import subprocess
    import sys

    code = (
        "from activeslam import get_motion_model, get_planner\n"
        "from activeslam.testing import check_motion_model, check_planner\n"
        "check_motion_model(get_motion_model('unicycle'), max_examples=5)\n"
        "check_planner(get_planner('greedy'), max_examples=2)\n"
    )
    environment = {k: v for k, v in os.environ.items() if k != "CI"}
    subprocess.run([sys.executable, "-c", code], cwd=tmp_path, env=environment, check=True)
    assert list(tmp_path.iterdir()) == []


def test_the_heading_convention_used_by_the_motion_checks():
    """The kit wraps heading differences as the models do; a full turn counts as none."""
    from activeslam.testing.numerics import wrapped_heading_difference

    a = np.array([1.0, 2.0, np.pi - 0.01])
    b = np.array([0.5, 2.0, -np.pi + 0.01])
    np.testing.assert_allclose(wrapped_heading_difference(a, b), [0.5, 0.0, wrap_angle(-0.02)])
