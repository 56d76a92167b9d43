"""
A custom scenario
=================

A scenario is a TOML document: models, robot, landmarks, the control set ``U`` and the run
length. This one gives the sensor a range of 6 m, so landmarks join the filter's state
only when the robot comes near them; the panels show the run after 8, 20 and 40 steps.
"""

import tempfile
from pathlib import Path

import matplotlib.pyplot as plt

import activeslam as slam
from activeslam.observers import OnStep
from activeslam.plot import draw_run, run_until

SCENARIO = """
[motion]
model = "unicycle"
dt = 1.0
noise_std = [0.05, 0.02]

[sensor]
model = "range_bearing"
noise_std = [0.1, 0.01]
max_range = 6.0

[robot]
pose = [0.0, 0.0, 0.0]
pose_std = [0.01, 0.01, 0.005]

[landmarks]
positions = [[4.0, 2.0], [9.0, -3.0], [3.0, 8.0], [-5.0, 4.0], [-3.0, -6.0]]

[controls]
speed = 1.0
turn_rates = [-0.4, 0.0, 0.4]

[run]
steps = 40
"""

with tempfile.TemporaryDirectory() as folder:
    path = Path(folder) / "near-sighted.toml"
    path.write_text(SCENARIO, encoding="utf-8")
    scenario = slam.load_scenario(path)

beliefs = []
run = slam.simulate(
    scenario, slam.get_planner("greedy"), seed=3, observers=[OnStep(lambda k, belief: beliefs.append(belief))]
)
figure, axes = plt.subplots(1, 3, figsize=(12, 5.2), layout="constrained")
for ax, k in zip(axes, [8, 20, 40], strict=True):
    draw_run(
        ax,
        run_until(run, k, beliefs[k]),
        sensor=scenario.sensor,
        title=f"step {k}: {beliefs[k].num_landmarks} landmarks known",
    )
figure.legend(*axes[-1].get_legend_handles_labels(), loc="outside lower center", ncols=4, fontsize="small")
