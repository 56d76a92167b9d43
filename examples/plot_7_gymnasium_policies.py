"""
Policies through the Gymnasium environment
==========================================

``activeslam.env`` puts a scenario's closed loop behind Gymnasium's API: an action is a
row of the control set, the observation the belief, the reward the decrease of trace(P)
over the step. Three policies drive it on ``paper-3``: a random one, the paper's greedy
planner as a policy (``planner_policy``), and a linear policy of a few lines whose weights
a random search picks on two training seeds. They are drawn against ``greedy`` and
``hybrid`` (``N0 = 3``) run by ``simulate`` on the same five test seeds: the same noise
for all (a seed's episode is ``simulate``'s run), so the curves differ by the policy alone.
"""

import gymnasium
import matplotlib.pyplot as plt
import numpy as np

import activeslam as slam
from activeslam.env import ENV_ID, FlatBelief, planner_policy

SCENARIO, STEPS, TEST_SEEDS = "paper-3", 50, range(5)
env = FlatBelief(gymnasium.make(ENV_ID, scenario=SCENARIO, steps=STEPS))
robot = env.layout["robot_mean"]


def traces(policy, seed):
    """trace(P) at every step k = 0 … N of the episode of ``seed`` under ``policy``."""
    observation, info = env.reset(seed=seed)
    values, done = [info["objective"]], False
    while not done:
        observation, _, terminated, truncated, info = env.step(policy(observation, info))
        values.append(info["objective"])
        done = terminated or truncated
    return np.array(values)


def linear(weights):
    """Turn towards the action whose score ``weights @ [cos φ, sin φ, x/10, y/10, 1]`` is largest."""

    def policy(observation, info):
        x, y, heading = observation[robot]
        return int(np.argmax(weights @ [np.cos(heading), np.sin(heading), x / 10, y / 10, 1.0]))

    return policy


# %%
# The linear policy's weights: the best of 30 random draws by the return (the decrease of
# trace(P) over the episode) on two training seeds, which are not the test seeds.
search = np.random.default_rng(0)
candidates = search.normal(size=(30, env.action_space.n, 5))


def training_return(weights):
    """The decrease of trace(P) over the two training episodes."""
    return sum(values[0] - values[-1] for values in (traces(linear(weights), seed) for seed in (100, 101)))


weights = max(candidates, key=training_return)

action_space = env.action_space
action_space.seed(0)
policies = {
    "random (env)": lambda observation, info: int(action_space.sample()),
    "linear (env)": linear(weights),
    "greedy as a policy (env)": planner_policy(slam.get_planner("greedy")),
}
curves = {name: np.array([traces(policy, seed) for seed in TEST_SEEDS]) for name, policy in policies.items()}
scenario = slam.load_scenario(SCENARIO)
baselines = {"greedy (simulate)": "greedy", "hybrid N0=3 (simulate)": "hybrid"}
for name, planner in baselines.items():
    runs = [slam.simulate(scenario, slam.get_planner(planner), steps=STEPS, seed=s) for s in TEST_SEEDS]
    curves[name] = np.array([run.trace for run in runs])

figure, ax = plt.subplots(figsize=(8, 4.5), layout="constrained")
for (name, values), style in zip(curves.items(), ["-", "-", "-", "--", ":"], strict=True):
    ax.plot(values.mean(axis=0), style, lw=1.5, label=name)
    print(f"{name:>24}: final trace(P) {values[:, -1].mean():.4g} (mean over {len(TEST_SEEDS)} seeds)")
ax.set_yscale("log")
ax.set_xlabel("step k")
ax.set_ylabel("trace(P), mean over 5 seeds")
ax.grid(True, which="both", lw=0.3)
ax.legend()
