"""activeslam: active EKF-SLAM with multi-step look-ahead trajectory planning."""

from __future__ import annotations

from importlib.metadata import version as _installed_version

from .belief import Belief, Ellipse
from .ekf import SlamEKF
from .errors import (
    ActiveSlamError,
    ConfigurationError,
    ControlError,
    FilterError,
    ObservationError,
    ScenarioError,
    UnknownComponentError,
)
from .hookspecs import hookimpl
from .models import MotionModel, SensorModel
from .planning import (
    DiagonalObjective,
    Objective,
    Planner,
    PlanningProblem,
    PlanResult,
    StochasticPlanner,
)
from .registry import (
    Registry,
    get_motion_model,
    get_objective,
    get_planner,
    get_plugin_manager,
    get_sensor_model,
)
from .scenario import Scenario, load_scenario
from .simulate import Run, simulate
from .specs import (
    MotionModelSpec,
    ObjectiveSpec,
    PlannerCapabilities,
    PlannerSpec,
    SensorModelSpec,
)

__version__: str = _installed_version("activeslam")
"""The installed distribution's version (``pyproject.toml`` holds the only copy)."""

__all__ = [
    "ActiveSlamError",
    "Belief",
    "ConfigurationError",
    "ControlError",
    "DiagonalObjective",
    "Ellipse",
    "FilterError",
    "MotionModel",
    "MotionModelSpec",
    "Objective",
    "ObjectiveSpec",
    "ObservationError",
    "PlanResult",
    "Planner",
    "PlannerCapabilities",
    "PlannerSpec",
    "PlanningProblem",
    "Registry",
    "Run",
    "Scenario",
    "ScenarioError",
    "SensorModel",
    "SensorModelSpec",
    "SlamEKF",
    "StochasticPlanner",
    "UnknownComponentError",
    "__version__",
    "get_motion_model",
    "get_objective",
    "get_planner",
    "get_plugin_manager",
    "get_sensor_model",
    "hookimpl",
    "load_scenario",
    "simulate",
]
