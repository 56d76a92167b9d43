"""
Writing a planner plugin
========================

A planner is any object with a ``name`` and a ``plan(belief, steps_left, problem)``
method. This one drives towards the landmark the filter knows least about; a hook
implementation registers it, and the registry then builds it by name like a built-in.
A distribution ships the same hook through an entry point (see the plugin guide).
"""

import matplotlib.pyplot as plt
import numpy as np

import activeslam as slam
from activeslam.planning import PlanResult
from activeslam.plot import draw_run
from activeslam.specs import PlannerCapabilities, PlannerSpec


class TowardsUncertainty:
    """Steer to the landmark whose 2×2 covariance block has the largest trace."""

    name = "towards_uncertainty"

    def plan(self, belief, steps_left, problem):
        slots = range(belief.num_landmarks)
        worst = max(slots, key=lambda s: np.trace(belief.cov[3 + 2 * s : 5 + 2 * s, 3 + 2 * s : 5 + 2 * s]))
        target = belief.landmark_means[worst]
        ends = [problem.motion.step(belief.robot_mean, u, None)[:2] for u in problem.controls]
        best = int(np.argmin([np.hypot(*(end - target)) for end in ends]))
        return PlanResult.from_indices(problem, [best], objective=None, nodes=len(ends), seconds=0.0)


class Plugin:
    @slam.hookimpl
    def activeslam_register_planners(self):
        capabilities = PlannerCapabilities(looks_ahead=False, stochastic=False, uses_objective=False)
        return [
            PlannerSpec(
                "towards_uncertainty", TowardsUncertainty, "steer to the least known landmark", capabilities
            )
        ]


manager = slam.get_plugin_manager(autoload=False)
manager.register(Plugin())
registry = slam.Registry(manager)
planner = registry.create("planner", "towards_uncertainty")

scenario = slam.load_scenario("paper-3")
run = slam.simulate(scenario, planner, steps=30, seed=0)
figure, ax = plt.subplots(figsize=(7, 5), layout="constrained")
draw_run(ax, run, sensor=scenario.sensor)
ax.legend(fontsize="x-small", loc="best")
