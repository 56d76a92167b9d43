"""Scenarios: models, robot, landmarks, control set and run length, loaded from TOML.

Every error names the file, the table and field, and what was expected; a scenario is
built whole or not at all.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from types import MappingProxyType
from typing import Any, TypeVar

import numpy as np

from .association import AssociationSettings
from .belief import Belief
from .ekf import DEFAULT_ITERATIONS, DEFAULT_UPDATE, MAX_ITERATIONS, FilterSettings, checked_update
from .errors import ConfigurationError, ScenarioError, UnknownComponentError
from .files import builtin_names, parse_toml, read_toml
from .geometry import default_bounds
from .metrics import DEFAULT_PRIOR_STD, MAX_PRIOR_STD
from .models import ROBOT_DIM, Array, MotionModel, SensorModel, clutter_of
from .numerics import is_psd, is_symmetric, smallest_eigenvalue
from .options import Option, integer, real_array, real_number
from .planning import PlanningProblem, Route, check_box, checked_bounds
from .registry import Registry, default_registry

TABLE_KEYS: dict[str, tuple[set[str], set[str]]] = {
    # table: (required keys, optional keys)
    "motion": ({"model"}, set()),
    "sensor": ({"model"}, set()),
    "robot": ({"pose"}, {"pose_std"}),
    "landmarks": ({"positions"}, set()),
    "controls": (set(), {"set", "speed", "turn_rates", "lower", "upper"}),
    "run": (set(), {"steps", "truth_noise", "max_distance"}),
    "belief": ({"mean", "cov"}, {"landmark_ids"}),
    "world": (set(), {"prior_std", "bounds"}),
    "filter": (set(), {"update", "iterations"}),
    "route": ({"waypoints"}, {"loops", "reach"}),
    "association": (set(), {"method", "gate_reject", "gate_augment", "gate_probability"}),
}
MODEL_TABLES = {"motion", "sensor"}
OPTIONAL_TABLES = {"run", "belief", "world", "filter", "route", "association"}

T = TypeVar("T")

MAX_COORDINATE = 1e6
"""Largest magnitude of a pose, landmark or belief mean entry [m, rad], and of a pose std."""
MAX_CONTROL = 1e3
"""Largest magnitude of a control entry (for the unicycle: m/s and rad/s)."""
MAX_COVARIANCE = 1e12
"""Largest magnitude of a ``belief.cov`` entry (a standard deviation of 1e6)."""
DEFAULT_FILTER = FilterSettings()
"""The filter of a scenario without a ``[filter]`` table: the standard EKF."""
DEFAULT_ASSOCIATION = AssociationSettings()
"""The association of a scenario without an ``[association]`` table: the sensor's labels."""
MAX_STEPS = 1_000_000
"""Longest run; a run keeps its whole trajectory in memory."""
MAX_LOOPS = 1_000_000
"""Most passes of a ``[route]`` over its waypoints."""
DEFAULT_STEPS = 50
"""``[run] steps`` of a scenario that does not give it."""
RUN_STEPS = Option("integer", DEFAULT_STEPS, "Steps of a run.", minimum=1, maximum=MAX_STEPS, name="steps")
"""How long a run may be, declared once: ``[run] steps``, a sweep file's ``steps`` and
``regret_horizon``, and the command line's ``--steps``, ``--steps-left``,
``--regret-horizon`` and ``animate --every`` are each bounded by it."""
MAX_DISTANCE = MAX_STEPS * MAX_CONTROL
"""Largest ``[run] max_distance`` [m]: about the most a run of :data:`MAX_STEPS` steps can
travel at controls of :data:`MAX_CONTROL` (for the built-in models, 1 s steps)."""


@dataclass(frozen=True, eq=False)
class Scenario:
    """A validated scenario: built models, truth, control set ``U`` and run settings."""

    name: str
    source: str
    motion: MotionModel
    sensor: SensorModel
    pose: Array
    pose_std: Array
    landmarks: Array
    controls: Array
    steps: int
    truth_noise: bool
    belief: Belief | None
    document: Mapping[str, Any]
    """The TOML tables as read, for records and stable keys."""
    bounds: Array
    """``[[x_min, y_min], [x_max, y_max]]`` of the world [m]: ``[world] bounds``, or
    :func:`~activeslam.geometry.default_bounds`."""
    control_box: tuple[Array, Array] | None = None
    """``(lower, upper)`` from ``[controls] lower/upper``, around ``controls``; or ``None``."""
    prior_std: float = DEFAULT_PRIOR_STD
    """``[world] prior_std`` [m]: how uncertain a landmark not yet mapped counts in
    :func:`~activeslam.metrics.world_uncertainty`."""
    max_distance: float | None = None
    """``[run] max_distance`` [m]: a run ends at the first step whose true path length
    reaches it (so planners compare at equal distance travelled); ``None``: only ``steps``
    ends it."""
    filter: FilterSettings = DEFAULT_FILTER
    """``[filter] update`` and ``iterations``: the filter's measurement update
    (:data:`~activeslam.ekf.UPDATES`; the standard EKF's by default)."""
    route: Route | None = None
    """``[route]``: the waypoints a route follower given none of its own visits; ``None``: none."""
    association: AssociationSettings = DEFAULT_ASSOCIATION
    """``[association]``: how the filter tells which landmark a measurement came from
    (:data:`~activeslam.association.METHODS`; by default the sensor's labels)."""

    @cached_property
    def problem(self) -> PlanningProblem:
        """The models, control set, box of controls, world and travel budget a planner works
        with: one object per scenario (planners that keep a record through a run may key it
        on the problem object)."""
        lower, upper = self.control_box or (None, None)
        return PlanningProblem(
            self.motion,
            self.sensor,
            self.controls,
            lower,
            upper,
            self.bounds,
            self.prior_std,
            self.route,
            self.max_distance,
        )

    @cached_property
    def clutter(self) -> tuple[float, float]:
        """``(clutter_rate, detection_probability)`` of the sensor
        (:func:`~activeslam.models.clutter_of`): read once, not at every step."""
        return clutter_of(self.sensor)

    @property
    def num_landmarks(self) -> int:
        """Landmarks in the world (not all need be in the belief)."""
        return int(self.landmarks.shape[0])


def builtin_scenarios() -> list[str]:
    """Names of the scenarios shipped with activeslam."""
    return builtin_names("scenarios")


def load_scenario(name_or_path: str | Path, *, registry: Registry | None = None) -> Scenario:
    """A built-in scenario by name, or a scenario TOML file by path."""
    document = read_toml(name_or_path, folder="scenarios", kind="scenario", error=ScenarioError)
    return scenario_from_tables(
        document.tables, source=document.source, name=document.name, registry=registry
    )


def parse_scenario(
    text: str,
    *,
    source: str = "<string>",
    name: str = "scenario",
    registry: Registry | None = None,
) -> Scenario:
    """A scenario from TOML text; ``source`` names it in error messages."""
    return scenario_from_tables(
        parse_toml(text, source, ScenarioError), source=source, name=name, registry=registry
    )


def scenario_from_tables(
    document: Mapping[str, Any],
    *,
    source: str = "<tables>",
    name: str = "scenario",
    registry: Registry | None = None,
) -> Scenario:
    """A scenario from already parsed tables (as :func:`tomllib.loads` returns them)."""
    registry = registry or default_registry()
    _check_layout(document, source)

    def field(table: str, key: str, read: Callable[[str, Any], T]) -> T:
        label = f"{table}.{key}"
        try:
            return read(label, document[table][key])
        except ConfigurationError as exc:
            raise ScenarioError(f"{source}: {exc}") from None

    motion = _build_model("motion", "motion_model", document, source, registry)
    sensor = _build_model("sensor", "sensor_model", document, source, registry)
    robot = document["robot"]
    pose = field("robot", "pose", lambda k, v: real_array(k, v, (ROBOT_DIM,), magnitude=MAX_COORDINATE))
    pose_std = (
        field(
            "robot",
            "pose_std",
            lambda k, v: real_array(k, v, (ROBOT_DIM,), nonnegative=True, magnitude=MAX_COORDINATE),
        )
        if "pose_std" in robot
        else np.zeros(ROBOT_DIM)
    )
    positions = document["landmarks"]["positions"]
    no_landmarks = isinstance(positions, list) and not positions  # `[]`: a world without any
    landmarks = (
        np.empty((0, 2))
        if no_landmarks
        else field(
            "landmarks", "positions", lambda k, v: real_array(k, v, (None, 2), magnitude=MAX_COORDINATE)
        )
    )
    _check_landmarks(landmarks, pose, source)
    controls = _read_controls(document["controls"], motion.control_dim, source)
    control_box = _read_control_box(document["controls"], controls, source)
    run = document.get("run", {})
    steps = field("run", "steps", lambda k, v: RUN_STEPS.check(v, k)) if "steps" in run else DEFAULT_STEPS
    max_distance = (
        field(
            "run",
            "max_distance",
            lambda k, v: real_number(k, v, strictly_positive=True, maximum=MAX_DISTANCE),
        )
        if "max_distance" in run
        else None
    )
    truth_noise = run.get("truth_noise", True)
    if not isinstance(truth_noise, bool):
        raise ScenarioError(f"{source}: run.truth_noise must be true or false, got {truth_noise!r}")
    belief = _read_belief(document["belief"], landmarks.shape[0], source) if "belief" in document else None
    world = document.get("world", {})
    prior_std = (
        field("world", "prior_std", lambda k, v: real_number(k, v, minimum=0.0, maximum=MAX_PRIOR_STD))
        if "prior_std" in world
        else DEFAULT_PRIOR_STD
    )
    bounds = _read_bounds(world, landmarks, pose, sensor, source)
    filter_table = document.get("filter", {})
    update = field("filter", "update", checked_update) if "update" in filter_table else DEFAULT_UPDATE
    iterations = (
        field("filter", "iterations", lambda k, v: integer(k, v, minimum=1, maximum=MAX_ITERATIONS))
        if "iterations" in filter_table
        else DEFAULT_ITERATIONS
    )
    route = _read_route(document["route"], source) if "route" in document else None
    association = _read_association(document.get("association", {}), sensor.obs_dim, source)
    for array in (pose, pose_std, landmarks, controls, bounds):
        array.flags.writeable = False
    return Scenario(
        name=name,
        source=source,
        motion=motion,
        sensor=sensor,
        pose=pose,
        pose_std=pose_std,
        landmarks=landmarks,
        controls=controls,
        steps=steps,
        truth_noise=truth_noise,
        belief=belief,
        document=MappingProxyType(dict(document)),
        bounds=bounds,
        control_box=control_box,
        prior_std=prior_std,
        max_distance=max_distance,
        filter=FilterSettings(update, iterations),
        route=route,
        association=association,
    )


def with_filter_update(
    scenario: Scenario, update: str, *, field: str = "update", registry: Registry | None = None
) -> Scenario:
    """``scenario`` with its filter's ``[filter] update`` set to ``update`` (a
    :class:`ConfigurationError` naming ``field`` if it is none of
    :data:`~activeslam.ekf.UPDATES`).

    ``scenario`` itself where it already updates so; else the scenario rebuilt from its
    tables with the setting (the default leaves no ``update`` entry, so that its runs keep
    their records and keys) and named ``name [update]``, so that reports tell the filters
    apart.
    """
    update = checked_update(field, update)
    if update == scenario.filter.update:
        return scenario
    tables = dict(scenario.document)
    settings = {k: v for k, v in tables.pop("filter", {}).items() if k != "update"}
    if update != DEFAULT_UPDATE:
        settings["update"] = update
    if settings:
        tables["filter"] = settings
    return scenario_from_tables(
        tables, source=scenario.source, name=f"{scenario.name} [{update}]", registry=registry
    )


def _check_layout(document: Mapping[str, Any], source: str) -> None:
    for table in document:
        if table not in TABLE_KEYS:
            raise ScenarioError(f"{source}: unknown table [{table}]; expected: {', '.join(TABLE_KEYS)}")
    for table, (required, optional) in TABLE_KEYS.items():
        if table not in document:
            if table in OPTIONAL_TABLES:
                continue
            raise ScenarioError(f"{source}: missing table [{table}]")
        content = document[table]
        if not isinstance(content, Mapping):
            raise ScenarioError(f"{source}: [{table}] must be a table, got {content!r}")
        for key in required - set(content):
            raise ScenarioError(f"{source}: missing field {table}.{key}")
        if table not in MODEL_TABLES:
            for key in set(content) - required - optional:
                raise ScenarioError(
                    f"{source}: unknown field {table}.{key}; expected: "
                    + ", ".join(sorted(required | optional))
                )


def _build_model(table: str, kind: str, document: Mapping[str, Any], source: str, registry: Registry) -> Any:
    options = dict(document[table])
    model = options.pop("model")
    if not isinstance(model, str):
        raise ScenarioError(f"{source}: {table}.model must be a plugin name, got {model!r}")
    try:
        return registry.create(kind, model, **options)
    except UnknownComponentError as exc:
        raise ScenarioError(f"{source}: {table}.model: {exc}") from None
    except ConfigurationError as exc:
        raise ScenarioError(f"{source}: [{table}] {exc}") from None


def _check_landmarks(landmarks: Array, pose: Array, source: str) -> None:
    """Landmarks are distinct and none is at the robot's start (range 0, no bearing)."""
    if np.unique(landmarks, axis=0).shape[0] != landmarks.shape[0]:
        raise ScenarioError(f"{source}: landmarks.positions has repeated positions")
    at_start = np.flatnonzero(np.all(landmarks == pose[:2], axis=1))
    if at_start.size:
        raise ScenarioError(
            f"{source}: landmarks.positions[{at_start[0]}] is at the robot's start robot.pose; "
            "its bearing is undefined"
        )


def _read_controls(table: Mapping[str, Any], control_dim: int, source: str) -> Array:
    try:
        if "set" in table:
            if {"speed", "turn_rates"} & set(table):
                raise ConfigurationError("controls: give either set or speed with turn_rates, not both")
            controls = real_array("controls.set", table["set"], (None, control_dim), magnitude=MAX_CONTROL)
        elif {"speed", "turn_rates"} <= set(table):
            speed = real_array("controls.speed", table["speed"], (), magnitude=MAX_CONTROL)
            turns = real_array("controls.turn_rates", table["turn_rates"], (None,), magnitude=MAX_CONTROL)
            controls = np.stack([np.full_like(turns, speed), turns], axis=-1)
        else:
            raise ConfigurationError("controls: give set = [[...], ...] or speed = v with turn_rates = [...]")
        if controls.shape[0] == 0:
            raise ConfigurationError("controls: the control set must not be empty")
        if np.unique(controls, axis=0).shape[0] != controls.shape[0]:
            raise ConfigurationError("controls: the control set has repeated controls")
    except ConfigurationError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    return controls


def _read_control_box(table: Mapping[str, Any], controls: Array, source: str) -> tuple[Array, Array] | None:
    """``(lower, upper)`` of ``[controls] lower/upper`` (both or neither), non-empty and
    holding the control set; ``None`` without them."""
    given = {"lower", "upper"} & set(table)
    if not given:
        return None
    try:
        if given != {"lower", "upper"}:
            missing = ({"lower", "upper"} - given).pop()
            raise ConfigurationError(f"controls.{missing}: a box of controls needs both lower and upper")
        dim = (controls.shape[1],)
        lower = real_array("controls.lower", table["lower"], dim, magnitude=MAX_CONTROL)
        upper = real_array("controls.upper", table["upper"], dim, magnitude=MAX_CONTROL)
        check_box(controls, lower, upper)
    except ConfigurationError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    for corner in (lower, upper):
        corner.flags.writeable = False
    return lower, upper


def _read_belief(table: Mapping[str, Any], num_landmarks: int, source: str) -> Belief:
    try:
        mean = real_array("belief.mean", table["mean"], (None,), magnitude=MAX_COORDINATE)
        default_ids = list(range((mean.shape[0] - ROBOT_DIM) // 2))
        ids = table.get("landmark_ids", default_ids)
        if not isinstance(ids, list) or not all(
            isinstance(i, int) and not isinstance(i, bool) and 0 <= i < num_landmarks for i in ids
        ):
            raise ConfigurationError(
                f"belief.landmark_ids must be indices into landmarks.positions "
                f"(0 to {num_landmarks - 1}), got {ids!r}"
            )
        if len(set(ids)) != len(ids):
            raise ConfigurationError(f"belief.landmark_ids must not repeat a landmark, got {ids!r}")
        n = ROBOT_DIM + 2 * len(ids)
        if mean.shape != (n,):
            raise ConfigurationError(
                f"belief.mean must have {n} entries (pose and {len(ids)} landmarks), got {mean.shape[0]}"
            )
        cov = real_array("belief.cov", table["cov"], (n, n), magnitude=MAX_COVARIANCE)
        if not is_symmetric(cov):
            raise ConfigurationError("belief.cov must be symmetric")
        if not is_psd(cov):
            raise ConfigurationError(
                "belief.cov must be positive semi-definite; smallest eigenvalue "
                f"{smallest_eigenvalue(cov):.3g}"
            )
        return Belief(mean, cov, tuple(ids))
    except ConfigurationError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def _read_association(table: Mapping[str, Any], obs_dim: int, source: str) -> AssociationSettings:
    """``[association]``'s settings (each field checked by :class:`AssociationSettings`,
    and against the sensor's ``obs_dim``, the error naming it); the defaults for a field not
    given."""
    try:
        settings = AssociationSettings(**table)
        settings.check_for_sensor(obs_dim)
        return settings
    except ConfigurationError as exc:
        raise ScenarioError(f"{source}: {exc}") from None


def _read_bounds(
    world: Mapping[str, Any], landmarks: Array, pose: Array, sensor: SensorModel, source: str
) -> Array:
    """``[[x_min, y_min], [x_max, y_max]]`` of ``[world] bounds``, holding every landmark;
    without it, :func:`~activeslam.geometry.default_bounds`."""
    if "bounds" not in world:
        return default_bounds(landmarks, pose, sensor)
    try:
        bounds = checked_bounds(real_array("world.bounds", world["bounds"], (2, 2), magnitude=MAX_COORDINATE))
        outside = np.flatnonzero(np.any((landmarks < bounds[0]) | (landmarks > bounds[1]), axis=1))
        if outside.size:
            i = int(outside[0])
            raise ConfigurationError(
                f"world.bounds = {bounds.tolist()} must contain the landmarks; "
                f"landmarks.positions[{i}] = {landmarks[i].tolist()} lies outside"
            )
    except ConfigurationError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    return bounds


def _read_route(table: Mapping[str, Any], source: str) -> Route:
    """``[route]``: at least one waypoint, ``loops`` a count from 1, ``reach`` positive."""
    try:
        waypoints = real_array("route.waypoints", table["waypoints"], (None, 2), magnitude=MAX_COORDINATE)
        if waypoints.shape[0] == 0:
            raise ConfigurationError("route.waypoints must hold at least one [x, y] point, got none")
        loops = (
            integer("route.loops", table["loops"], minimum=1, maximum=MAX_LOOPS) if "loops" in table else None
        )
        reach = (
            real_number("route.reach", table["reach"], strictly_positive=True, maximum=MAX_COORDINATE)
            if "reach" in table
            else None
        )
    except ConfigurationError as exc:
        raise ScenarioError(f"{source}: {exc}") from None
    waypoints.flags.writeable = False
    return Route(waypoints, loops, reach)
