"""
Exploring a world
=================

On ``world-35`` (35 landmarks over 100 m × 100 m, a 20 m / 180° sensor, 500 steps) the
robot starts knowing no landmark. ``hybrid`` plans under the paper's Assumption II (no new
landmark will be seen), so it keeps to the landmarks it knows; ``explore`` plans over the
same landmarks plus virtual ones on the ground not yet seen, so seeing new ground pays;
``lawnmower`` sweeps the bounds in lanes; ``circular`` drives one circle. All four on one
seed (the same noise), drawn on the world map with the final 95 % ellipses, the sensor's
footprint at the end and the world's bounds; then the share of the world mapped over time.
"""

import matplotlib.pyplot as plt

import activeslam as slam
from activeslam.plot import draw_run

scenario = slam.load_scenario("world-35")
planners = {
    "circular": slam.get_planner("circular", index=3),
    "lawnmower": slam.get_planner("lawnmower"),
    "hybrid": slam.get_planner("hybrid", horizon=3),
    "explore": slam.get_planner("explore", horizon=3),
}
runs = {name: slam.simulate(scenario, planner, seed=0) for name, planner in planners.items()}

figure, axes = plt.subplots(2, 2, figsize=(10, 10), layout="constrained")
for ax, (name, run) in zip(axes.flat, runs.items(), strict=True):
    print(
        f"{name:>9}: mapped {run.mapped}/{run.num_landmarks}, "
        f"world_uncertainty {run.final_world_uncertainty:.4g}, map RMSE {run.map_rmse:.3g} m"
    )
    draw_run(
        ax,
        run,
        sensor=scenario.sensor,
        bounds=scenario.bounds,
        title=f"{name}: {run.mapped} of {run.num_landmarks} mapped, "
        f"world_uncertainty {run.final_world_uncertainty:.4g}",
    )
axes[0, 0].legend(fontsize="x-small", loc="upper left")

# %%
# The mapped share over time: ``Run.mapped_per_step`` counts the landmarks in the belief at
# every step. Circling and keeping to known landmarks leave most of the world unmapped,
# and ``world_uncertainty`` counts each unmapped landmark at the prior's 2 · 10² m².

figure, ax = plt.subplots(figsize=(7, 4), layout="constrained")
for name, run in runs.items():
    ax.plot(100 * run.mapped_per_step / run.num_landmarks, label=name)
ax.set_xlabel("step k")
ax.set_ylabel("landmarks mapped [%]")
ax.set_ylim(0, 100)
ax.grid(True, lw=0.3)
ax.legend()
