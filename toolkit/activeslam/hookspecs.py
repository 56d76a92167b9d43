"""The hooks through which plugins, the built-in ones included, add components.

Each hook takes no argument and returns the specs of what the plugin adds. Implement any
subset of them in a module or class marked with :data:`hookimpl` and expose it under the
``activeslam`` entry-point group.
"""

from __future__ import annotations

import pluggy

from .specs import MotionModelSpec, ObjectiveSpec, PlannerSpec, SensorModelSpec

PROJECT_NAME = "activeslam"

hookspec = pluggy.HookspecMarker(PROJECT_NAME)
hookimpl = pluggy.HookimplMarker(PROJECT_NAME)


@hookspec
def activeslam_register_planners() -> list[PlannerSpec]:
    """Add planners: components that choose the next control from a belief.

    A planner's factory takes keyword options and returns an object with
    ``plan(belief, steps_left, problem) -> PlanResult``.

    :returns: the planner specs this plugin adds (an empty list adds none).
    """


@hookspec
def activeslam_register_motion_models() -> list[MotionModelSpec]:
    """Add motion models: ``step``, ``jacobians`` and ``noise_cov`` of a robot.

    The factory takes the keyword options of a scenario's ``[motion]`` table.

    :returns: the motion model specs this plugin adds (an empty list adds none).
    """


@hookspec
def activeslam_register_sensor_models() -> list[SensorModelSpec]:
    """Add sensor models: observation, its Jacobians, visibility and inverse observation.

    The factory takes the keyword options of a scenario's ``[sensor]`` table.

    :returns: the sensor model specs this plugin adds (an empty list adds none).
    """


@hookspec
def activeslam_register_objectives() -> list[ObjectiveSpec]:
    """Add objectives: scalar costs of covariance matrices that planners minimise.

    An objective maps covariances ``(..., n, n)`` to costs ``(...)``; lower is better.

    :returns: the objective specs this plugin adds (an empty list adds none).
    """
