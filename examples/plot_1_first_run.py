"""
A first run
===========

Load a built-in scenario, run two planners on the same seed and draw each run: the true
path, the filter's estimate and the 95 % ellipses at the end. The same seed gives both
planners the same noise (common random numbers), so the difference is the planner's.
"""

import matplotlib.pyplot as plt

import activeslam as slam
from activeslam.plot import draw_run

scenario = slam.load_scenario("paper-7")
figure, axes = plt.subplots(1, 2, figsize=(10, 4.5), layout="constrained")
for ax, planner in zip(
    axes, [slam.get_planner("circular", index=4), slam.get_planner("greedy")], strict=True
):
    run = slam.simulate(scenario, planner, steps=30, seed=1)
    print(f"{run.planner:>8}: trace(P)/M = {run.final_trace_per_state:.4g}")
    draw_run(ax, run, sensor=scenario.sensor)
axes[0].legend(fontsize="x-small", loc="lower left")
