"""The Gymnasium environment: planners as policies reproduce simulate bit for bit, the
checker and the vector API accept it, the observation and reward say what they claim, and
bad arguments are one line."""

from __future__ import annotations

from dataclasses import replace

import gymnasium
import numpy as np
import pytest
from gymnasium.utils.env_checker import check_env

from activeslam import get_planner, load_scenario, simulate
from activeslam.env import (
    ENV_ID,
    WORLD_UNCERTAINTY,
    ActiveSlamEnv,
    FlatBelief,
    observation_space,
    planner_policy,
)
from activeslam.errors import ActiveSlamError, ConfigurationError, ControlError, ScenarioError
from activeslam.observers import OnStep
from activeslam.plot import animation_title, figure_pixels, metric_label, run_figure, run_until
from activeslam.registry import default_registry
from activeslam.simulate import initial_belief
from helpers import variant_scenario
from tolerances import EXACT_TOLERANCE

BOX_ACTION_WARNINGS = [
    # The boxes of paper-3-box and paper-7-box fix the speed (lower = upper = 1 m/s) and are
    # not [-1, 1]: Gymnasium's advice on a Box action space, which Box(lower, upper) takes
    # as the scenario gives it.
    pytest.mark.filterwarnings("ignore:.*A Box action space maximum and minimum values are equal"),
    pytest.mark.filterwarnings("ignore:.*For Box action spaces, we recommend using a symmetric"),
]


def episode(env, policy, seed):
    """Drive ``env`` with ``policy`` from ``reset(seed)`` to its end: the controls applied,
    the last info, the rewards and the observations."""
    observation, info = env.reset(seed=seed)
    controls, rewards, observations = [], [], [observation]
    terminated = truncated = False
    while not (terminated or truncated):
        observation, reward, terminated, truncated, info = env.step(policy(observation, info))
        controls.append(info["control"])
        rewards.append(reward)
        observations.append(observation)
    return np.array(controls), info, rewards, observations


PLANNER_OPTIONS = {"waypoints": {"waypoints": [[6.0, 2.0], [0.0, 6.0]]}}
"""Options of the built-in planners that need some to plan."""
BOXED = {"paper-3": "paper-3-box", "paper-7": "paper-7-box"}
"""Where ``continuous``, which chooses inside a box of controls, runs instead."""
EXHAUSTIVE = {"mpc", "nstep"}
"""Planners that search every sequence to the run's end: short runs."""


def planner_cases():
    for scenario, steps in (("paper-3", 8), ("paper-7", 5), ("world-35", 20)):
        for name in sorted(default_registry().components("planner")):
            if name == "continuous":
                if scenario not in BOXED:
                    continue  # world-35 has no box of controls
                boxed = BOXED[scenario]
                yield pytest.param(boxed, name, steps, id=f"{boxed}-{name}", marks=BOX_ACTION_WARNINGS)
            else:
                length = 5 if name in EXHAUSTIVE else steps
                yield pytest.param(scenario, name, length, id=f"{scenario}-{name}")


@pytest.mark.parametrize(("scenario", "name", "steps"), list(planner_cases()))
def test_every_built_in_planner_as_a_policy_is_simulates_run_bit_for_bit(scenario, name, steps):
    planner = get_planner(name, **PLANNER_OPTIONS.get(name, {}))
    env = gymnasium.make(ENV_ID, scenario=scenario, steps=steps)
    controls, info, _, _ = episode(env, planner_policy(planner), seed=7)
    run = simulate(load_scenario(scenario), planner, steps=steps, seed=7)
    np.testing.assert_array_equal(controls, run.controls)
    np.testing.assert_array_equal(info["belief"]["cov"], run.final_belief.cov)
    np.testing.assert_array_equal(info["belief"]["mean"], run.final_belief.mean)
    assert tuple(info["belief"]["landmark_ids"]) == run.final_belief.landmark_ids
    np.testing.assert_array_equal(info["true_pose"], run.true_poses[-1])


def test_the_mask_follows_the_map_as_world_35_is_discovered():
    env = ActiveSlamEnv("world-35", steps=30)
    beliefs = []
    planner = get_planner("explore")
    run = simulate(
        env.scenario, planner, steps=30, seed=2, observers=[OnStep(lambda k, b: beliefs.append(b))]
    )
    _, _, _, observations = episode(env, planner_policy(planner), seed=2)
    masks = [int(o["landmark_mask"].sum()) for o in observations]
    assert masks == run.mapped_per_step.tolist()
    assert len(set(masks)) > 3
    for observation, belief in zip(observations, beliefs, strict=True):
        assert observation in env.observation_space
        mapped = np.flatnonzero(observation["landmark_mask"])
        assert sorted(mapped.tolist()) == sorted(belief.landmark_ids)
        for landmark in belief.landmark_ids:
            np.testing.assert_array_equal(
                observation["landmark_means"][landmark], belief.landmark_mean(landmark)
            )
            np.testing.assert_array_equal(
                observation["landmark_covs"][landmark], belief.landmark_cov(landmark)
            )
        unmapped = np.setdiff1d(np.arange(env.scenario.num_landmarks), mapped)
        assert not observation["landmark_means"][unmapped].any()
        assert not observation["landmark_covs"][unmapped].any()
        np.testing.assert_array_equal(observation["robot_mean"], belief.robot_mean)
        np.testing.assert_array_equal(observation["robot_cov"], belief.robot_cov)


def test_check_env_passes_for_a_discrete_scenario():
    env = gymnasium.make(f"activeslam.env:{ENV_ID}", scenario="paper-3", steps=10)  # the module named
    assert env.action_space == gymnasium.spaces.Discrete(3)
    check_env(env.unwrapped)


@BOX_ACTION_WARNINGS[0]
@BOX_ACTION_WARNINGS[1]
def test_check_env_passes_for_a_boxed_scenario():
    env = gymnasium.make(ENV_ID, scenario="paper-3-box", steps=10)
    scenario = load_scenario("paper-3-box")
    assert isinstance(env.action_space, gymnasium.spaces.Box)
    np.testing.assert_array_equal(env.action_space.low, scenario.control_box[0])
    np.testing.assert_array_equal(env.action_space.high, scenario.control_box[1])
    check_env(env.unwrapped)


def test_two_environments_run_under_gymnasium_vector_as_two_runs():
    steps = 6
    envs = gymnasium.vector.SyncVectorEnv(
        [lambda: gymnasium.make(ENV_ID, scenario="paper-7", steps=steps) for _ in range(2)]
    )
    observations, _ = envs.reset(seed=3)  # the sub-environments take seeds 3 and 4
    assert observations["landmark_means"].shape == (2, 7, 2)
    actions = np.array([1, 3])
    for k in range(steps):
        observations, rewards, terminated, _, infos = envs.step(actions)
        assert rewards.shape == (2,)
        assert terminated.tolist() == [k == steps - 1] * 2
    for index, seed in enumerate((3, 4)):
        run = simulate(
            load_scenario("paper-7"),
            get_planner("circular", index=int(actions[index])),
            steps=steps,
            seed=seed,
        )
        np.testing.assert_array_equal(infos["belief"]["cov"][index], run.final_belief.cov)
    envs.close()


@pytest.mark.parametrize(
    ("scenario", "objective", "final"),
    [
        ("world-35", "trace", lambda run: run.final_trace),
        ("world-35", WORLD_UNCERTAINTY, lambda run: run.final_world_uncertainty),
        # world-35 starts from the exact pose: log det(P_0) is -inf there (docs/gymnasium.md)
        ("paper-7", "logdet", lambda run: float(np.linalg.slogdet(run.final_belief.cov)[1])),
    ],
)
def test_the_reward_is_the_objectives_decrease_and_info_holds_the_terminal_value(scenario, objective, final):
    env = ActiveSlamEnv(scenario, objective=objective, steps=15)
    planner = get_planner("greedy")
    _, info, rewards, _ = episode(env, planner_policy(planner), seed=1)
    run = simulate(env.scenario, planner, steps=15, seed=1)
    assert info["objective"] == final(run)
    _, first = env.reset(seed=1)
    assert sum(rewards) == pytest.approx(first["objective"] - final(run), rel=EXACT_TOLERANCE)
    assert all(isinstance(r, float) and np.isfinite(r) for r in rewards)


def test_an_episode_ends_at_max_distance_as_the_run_does(tmp_path):
    path = variant_scenario(tmp_path / "short.toml", "paper-3", run={"steps": 50, "max_distance": 4.5})
    env = ActiveSlamEnv(path)
    controls, info, _, _ = episode(env, planner_policy(get_planner("circular")), seed=0)
    run = simulate(env.scenario, get_planner("circular"), seed=0)
    assert len(controls) == len(run.controls) == 5
    assert info["steps_left"] == 45


def test_gymnasiums_time_limit_truncates_and_the_environment_never_does():
    env = gymnasium.make(ENV_ID, scenario="paper-3", steps=10, max_episode_steps=3)
    env.reset(seed=0)
    ends = [env.step(0)[2:4] for _ in range(3)]
    assert ends == [(False, False), (False, False), (False, True)]


def test_reset_with_a_seed_is_simulates_seed_and_without_one_follows_the_first():
    env = ActiveSlamEnv("paper-3", steps=4)
    _, info = env.reset(seed=12)
    assert info["seed"] == 12
    first = initial_belief(env.scenario, seed=12)
    np.testing.assert_array_equal(info["belief"]["mean"], first.mean)
    np.testing.assert_array_equal(info["belief"]["cov"], first.cov)
    drawn = [env.reset()[1]["seed"] for _ in range(3)]
    env.reset(seed=12)
    assert [env.reset()[1]["seed"] for _ in range(3)] == drawn
    assert len(set(drawn)) == 3


def test_steps_in_reset_options_set_the_episodes_length():
    env = ActiveSlamEnv("paper-3", steps=10)
    env.reset(seed=0, options={"steps": 2})
    assert env.step(0)[2] is False
    assert env.step(0)[2] is True


def test_flat_belief_lays_the_observation_out_as_it_says():
    env = FlatBelief(ActiveSlamEnv("paper-7", steps=3))
    flat, _ = env.reset(seed=0)
    observation, _ = ActiveSlamEnv("paper-7", steps=3).reset(seed=0)
    assert flat.shape == (3 + 9 + 7 * (2 + 4 + 1),)
    assert flat.dtype == np.float64
    for name, part in env.layout.items():
        np.testing.assert_array_equal(flat[part], np.ravel(observation[name]).astype(float))
    assert sorted(env.layout) == sorted(observation_space(7))


def test_render_draws_the_frame_animate_draws_at_the_step():
    env = gymnasium.make(ENV_ID, scenario="paper-3", steps=12, render_mode="rgb_array")
    planner = get_planner("greedy")
    policy = planner_policy(planner)
    observation, info = env.reset(seed=5)
    for _ in range(4):
        observation, _, _, _, info = env.step(policy(observation, info))
    frame = env.render()
    assert frame.dtype == np.uint8
    assert frame.ndim == 3
    assert frame.shape[2] == 3
    beliefs = []
    scenario = load_scenario("paper-3")
    run = simulate(scenario, planner, steps=12, seed=5, observers=[OnStep(lambda k, b: beliefs.append(b))])
    shown = run_until(run, 4, beliefs[4])
    value = float(np.trace(beliefs[4].cov))
    title = animation_title(replace(shown, planner="agent"), 4, metric_label("trace"), value, 12)
    np.testing.assert_array_equal(
        frame, figure_pixels(run_figure(shown, sensor=scenario.sensor, title=title))
    )
    assert ActiveSlamEnv("paper-3").render() is None


def one_line(excinfo) -> str:
    message = str(excinfo.value)
    assert "\n" not in message
    return message


def test_a_scenario_that_does_not_exist_is_one_line():
    with pytest.raises(ScenarioError) as excinfo:
        gymnasium.make(ENV_ID, scenario="paper-9")
    assert one_line(excinfo).startswith("paper-9: no such file, and no built-in scenario of that name")


def outside_actions():
    for action in (3, -1, 1.0, "1", None, [0]):
        yield pytest.param("paper-3", action, "Discrete(3)", id=f"paper-3-{action!r}")
    for action in ([1.0, 0.5], [0.9, 0.0], [1.0, np.nan], [1.0], 2, "1", None, {"v": 1}):
        yield pytest.param(
            "paper-3-box", action, "Box", id=f"paper-3-box-{action!r}", marks=BOX_ACTION_WARNINGS
        )


@pytest.mark.parametrize(("scenario", "action", "space"), list(outside_actions()))
def test_an_action_outside_the_space_is_one_line_and_changes_nothing(scenario, action, space):
    env = gymnasium.make(ENV_ID, scenario=scenario, steps=5)
    env.reset(seed=0)
    with pytest.raises(ControlError) as excinfo:
        env.step(action)
    assert f"is not in the action space {space}" in one_line(excinfo)
    assert env.step(env.action_space.sample())[4]["k"] == 1  # the episode goes on from k = 0


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ("steps=3", "reset options must be a dict, got 'steps=3'"),
        (["steps"], "reset options must be a dict, got ['steps']"),
        ({"steps": "3"}, "options['steps'] must be an integer, got '3'"),
        ({"steps": 0}, "options['steps'] must be at least 1, got 0"),
        ({"seed": 3}, "unknown reset option 'seed'; known: steps"),
    ],
)
def test_reset_options_of_the_wrong_type_are_one_line(options, message):
    env = ActiveSlamEnv("paper-3")
    with pytest.raises(ConfigurationError) as excinfo:
        env.reset(seed=0, options=options)
    assert one_line(excinfo) == message


@pytest.mark.parametrize(
    ("seed", "message"), [(-1, "seed must be at least 0"), ("1", "seed must be an integer")]
)
def test_a_bad_seed_is_one_line(seed, message):
    with pytest.raises(ConfigurationError) as excinfo:
        ActiveSlamEnv("paper-3").reset(seed=seed)
    assert message in one_line(excinfo)


@pytest.mark.parametrize(
    ("arguments", "message"),
    [
        ({"objective": "volume"}, "objective: unknown objective 'volume'; known: landmark_logdet"),
        ({"objective": 3}, "objective must be an objective's name or an Objective, got 3"),
        ({"steps": 0}, "steps must be at least 1, got 0"),
        ({"render_mode": "human"}, "render_mode must be 'rgb_array' or None, got 'human'"),
    ],
)
def test_bad_environment_arguments_are_one_line(arguments, message):
    with pytest.raises(ConfigurationError) as excinfo:
        ActiveSlamEnv("paper-3", **arguments)
    assert message in one_line(excinfo)
    if "volume" in message:
        assert one_line(excinfo).endswith(f", {WORLD_UNCERTAINTY}")


def test_a_step_out_of_an_episode_is_one_line():
    env = ActiveSlamEnv("paper-3", steps=1)
    with pytest.raises(ControlError, match=r"call reset\(\) first"):
        env.step(0)
    env.reset(seed=0)
    assert env.step(0)[2] is True
    with pytest.raises(ControlError, match=r"call reset\(\) first"):
        env.step(0)
    with pytest.raises(gymnasium.error.ResetNeeded):  # Gymnasium's own, through make's wrappers
        gymnasium.make(ENV_ID, scenario="paper-3").step(0)


def test_a_planner_policy_needs_a_planner_and_an_episodes_start():
    with pytest.raises(ConfigurationError, match="planner must be a Planner"):
        planner_policy("greedy")
    env = ActiveSlamEnv("paper-3", steps=3)
    observation, info = env.reset(seed=0)
    observation, _, _, _, info = env.step(0)
    with pytest.raises(ActiveSlamError, match="starts at an episode's first step"):
        planner_policy(get_planner("greedy"))(observation, info)


def test_a_planner_policy_checks_a_belief_that_was_written():
    env = ActiveSlamEnv("paper-3", steps=3)
    observation, info = env.reset(seed=0)
    assert not info["belief"]["cov"].flags.writeable  # the filter's own, taken as it is
    policy = planner_policy(get_planner("greedy"))
    edited = {**info, "belief": {**info["belief"], "cov": -np.array(info["belief"]["cov"])}}
    with pytest.raises(ActiveSlamError, match="info's belief: belief cov must be positive semi-definite"):
        policy(observation, edited)
    assert policy(observation, info) in range(3)
