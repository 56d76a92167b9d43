"""The plugin manager and lookups of components by kind and name.

Built-in plugins register by module path (as pytest's ``default_plugins`` do), then
third-party plugins load from the ``activeslam`` entry-point group, then
``check_pending()`` fails loudly on a misspelt hook.
"""

from __future__ import annotations

import importlib
import os
from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cache
from typing import Any, Literal, overload

import pluggy

from . import hookspecs
from .errors import ConfigurationError, UnknownComponentError
from .models import MotionModel, SensorModel
from .options import Option
from .planning import Objective, Planner
from .specs import SPEC_TYPES, ComponentSpec, PlannerSpec, signature_of

DEFAULT_PLUGINS: tuple[str, ...] = (
    "activeslam_plugins.models",
    "activeslam_plugins.objectives",
    "activeslam_plugins.planners",
    "activeslam_plugins.routes",
    "activeslam_plugins.active",
)
"""Module paths of the built-in plugins."""

DEFAULT_OBJECTIVE = "trace"
"""The name of the objective planners minimise unless told otherwise: ``trace(P_N|N)``,
the paper's. Decided here alone: :meth:`Registry.objective` resolves it, and whatever
needs an objective and was given none (a planner built by name, a run, a sweep, the
conformance kit) asks the registry."""

ENTRY_POINT_GROUP = "activeslam"
DISABLE_AUTOLOAD_ENV = "ACTIVESLAM_DISABLE_PLUGIN_AUTOLOAD"
"""Set to a non-empty value to skip loading third-party plugins from entry points."""

BUILT_IN = "built-in"

HOOK_OF_KIND: dict[str, str] = {
    "planner": "activeslam_register_planners",
    "motion_model": "activeslam_register_motion_models",
    "sensor_model": "activeslam_register_sensor_models",
    "objective": "activeslam_register_objectives",
}
SPEC_TYPE_OF_KIND: dict[str, type[ComponentSpec]] = {spec.kind: spec for spec in SPEC_TYPES}
PROTOCOL_OF_KIND: dict[str, type] = {
    "planner": Planner,
    "motion_model": MotionModel,
    "sensor_model": SensorModel,
    "objective": Objective,
}
"""What a factory of each kind must return (checked on every :meth:`Registry.create`)."""


def get_plugin_manager(*, autoload: bool | None = None) -> pluggy.PluginManager:
    """A new plugin manager holding the built-ins and, unless disabled, entry points.

    ``autoload=None`` loads entry points unless ``ACTIVESLAM_DISABLE_PLUGIN_AUTOLOAD`` is set.
    """
    manager = pluggy.PluginManager(hookspecs.PROJECT_NAME)
    manager.add_hookspecs(hookspecs)
    for path in DEFAULT_PLUGINS:
        manager.register(importlib.import_module(path), name=path)
    if autoload is None:
        autoload = not os.environ.get(DISABLE_AUTOLOAD_ENV)
    if autoload:
        manager.load_setuptools_entrypoints(ENTRY_POINT_GROUP)
    manager.check_pending()
    return manager


@dataclass(frozen=True)
class Registered:
    """A component spec and where it came from (``built-in``, or distribution and version)."""

    spec: ComponentSpec
    origin: str

    @property
    def kind(self) -> str:
        """One of ``planner``, ``motion_model``, ``sensor_model``, ``objective``."""
        return self.spec.kind


class Registry:
    """Components by kind and name, gathered from one plugin manager."""

    def __init__(self, manager: pluggy.PluginManager | None = None) -> None:
        self.manager = manager if manager is not None else get_plugin_manager()
        origins = self._origins()
        self._by_kind = {kind: self._collect(kind, origins) for kind in HOOK_OF_KIND}

    def _origins(self) -> dict[int, str]:
        origins = {
            id(plugin): f"{dist.project_name} {dist.version}"
            for plugin, dist in self.manager.list_plugin_distinfo()
        }
        for path in DEFAULT_PLUGINS:
            origins[id(self.manager.get_plugin(path))] = BUILT_IN
        return origins

    def _collect(self, kind: str, origins: Mapping[int, str]) -> dict[str, Registered]:
        expected = SPEC_TYPE_OF_KIND[kind]
        found: dict[str, Registered] = {}
        caller = getattr(self.manager.hook, HOOK_OF_KIND[kind])
        for impl in reversed(caller.get_hookimpls()):
            origin = origins.get(id(impl.plugin), impl.plugin_name)
            specs = impl.function()
            if not isinstance(specs, list | tuple) or not all(isinstance(spec, expected) for spec in specs):
                raise ConfigurationError(
                    f"plugin {impl.plugin_name!r}: {HOOK_OF_KIND[kind]} must return a list of "
                    f"{expected.__name__}, got {specs!r}"
                )
            for spec in specs:
                if spec.name in found:
                    raise ConfigurationError(
                        f"{kind.replace('_', ' ')} {spec.name!r} is registered twice: by "
                        f"{found[spec.name].origin} and by {origin}"
                    )
                found[spec.name] = Registered(spec, origin)
        return found

    def components(self, kind: str) -> Mapping[str, Registered]:
        """Registered components of ``kind``, by name; :class:`ConfigurationError` for an
        unknown kind, naming the known ones."""
        if kind not in self._by_kind:
            raise ConfigurationError(f"unknown component kind {kind!r}; known: " + ", ".join(self._by_kind))
        return self._by_kind[kind]

    def listing(self) -> list[Registered]:
        """Every component, grouped by kind, sorted by name within a kind."""
        return [entry for kind in HOOK_OF_KIND for _, entry in sorted(self._by_kind[kind].items())]

    def options(self, spec: ComponentSpec) -> list[Option]:
        """The options of ``spec`` as this registry builds it: its declarations, with the
        default of a planner's ``objective`` (its capabilities say ``uses_objective``) that
        :meth:`build` fills in."""
        found = spec.options()
        if not (isinstance(spec, PlannerSpec) and spec.capabilities.uses_objective):
            return found
        return [replace(o, default=DEFAULT_OBJECTIVE) if o.name == "objective" else o for o in found]

    def objective(self, name: str | None = None) -> Objective:
        """A new objective ``name`` (built without options); without a name, the default
        objective (:data:`DEFAULT_OBJECTIVE`)."""
        return self.create("objective", DEFAULT_OBJECTIVE if name is None else name)

    def spec(self, kind: str, name: str) -> ComponentSpec:
        """The spec of component ``name``; :class:`UnknownComponentError` lists the known."""
        found = self.components(kind)
        if name not in found:
            raise UnknownComponentError(kind, name, list(found))
        return found[name].spec

    @overload
    def create(self, kind: Literal["planner"], name: str, /, **options: Any) -> Planner: ...
    @overload
    def create(self, kind: Literal["motion_model"], name: str, /, **options: Any) -> MotionModel: ...
    @overload
    def create(self, kind: Literal["sensor_model"], name: str, /, **options: Any) -> SensorModel: ...
    @overload
    def create(self, kind: Literal["objective"], name: str, /, **options: Any) -> Objective: ...
    @overload
    def create(self, kind: str, name: str, /, **options: Any) -> Any: ...

    def create(self, kind: str, name: str, /, **options: Any) -> Any:
        """Build component ``name`` of ``kind`` with keyword ``options`` (see :meth:`build`).

        Parameters
        ----------
        kind
            ``planner``, ``motion_model``, ``sensor_model`` or ``objective`` (positional
            only, as ``name`` is, so that an option of that name, from a file or ``-o``, is
            refused as the factory's instead of taken for them).
        name
            The component's registered name.
        **options
            Its factory's keyword options.

        Returns
        -------
        Any
            A new component, of the kind's protocol.

        Raises
        ------
        UnknownComponentError
            If ``name`` is not registered under ``kind``; the message lists those that are.
        ConfigurationError
            If ``kind`` is unknown, or an option is unknown, missing or rejected.
        """
        return self.build(self.spec(kind, name), **options)

    def build(self, spec: ComponentSpec, /, **options: Any) -> Any:
        """Build the component of ``spec`` (registered here or not) with keyword ``options``,
        checked against its factory.

        For a planner whose capabilities say ``uses_objective``, an ``objective`` option given
        by name is resolved in this registry, and a missing one is
        :data:`DEFAULT_OBJECTIVE`; the factory gets an
        :class:`~activeslam.planning.Objective`. The built component must be of the kind's
        protocol (a planner factory returns a :class:`~activeslam.planning.Planner`).

        Parameters
        ----------
        spec
            The component's spec.
        **options
            Its factory's keyword options.

        Returns
        -------
        Any
            The new component.

        Raises
        ------
        ConfigurationError
            If an option is unknown or missing, the factory rejects one, the objective is
            not registered, or the factory returns no instance of the kind's protocol; the
            message names the component.
        """
        kind = spec.kind
        label = f"{kind.replace('_', ' ')} {spec.name!r}"
        if isinstance(spec, PlannerSpec) and spec.capabilities.uses_objective:
            options = {**options, "objective": self._objective(label, options.get("objective"))}
        try:
            signature_of(spec.factory).bind(**options)
        except TypeError as exc:
            accepted = [option.name for option in spec.options()]
            raise ConfigurationError(
                f"{label}: {exc}; it takes: {', '.join(accepted) or 'no options'}"
            ) from None
        try:
            component = spec.factory(**options)
        except ConfigurationError as exc:
            raise ConfigurationError(f"{label}: {exc}") from None
        protocol = PROTOCOL_OF_KIND[kind]
        if not isinstance(component, protocol):
            raise ConfigurationError(
                f"{label}: its factory returned {component!r}, which is not a {protocol.__name__} "
                f"(see activeslam.{protocol.__module__.rsplit('.', 1)[-1]}.{protocol.__name__})"
            )
        return component

    def _objective(self, label: str, value: Any) -> Objective:
        """The objective option of a planner: built by name in this registry, or as given."""
        if value is None or isinstance(value, str):
            try:
                return self.objective(value)
            except ConfigurationError as exc:
                raise ConfigurationError(f"{label}: option objective: {exc}") from None
        if not isinstance(value, Objective):
            raise ConfigurationError(
                f"{label}: option objective must be an objective's name or an Objective, got {value!r}"
            )
        return value


@cache
def default_registry() -> Registry:
    """The registry of a default plugin manager, built once per process on first use."""
    return Registry()


def get_planner(name: str, *, registry: Registry | None = None, **options: Any) -> Planner:
    """A new planner ``name`` built with ``options``.

    Parameters
    ----------
    name
        Its registered name (``activeslam plugins`` lists them).
    registry
        Where to look it up (default: the default registry, built-ins and installed plugins).
    **options
        Its factory's keyword options.

    Returns
    -------
    Planner
        A new instance.

    Raises
    ------
    UnknownComponentError
        If no planner of that name is registered; the message lists those that are.
    ConfigurationError
        If an option is unknown, missing or rejected by the factory; the message names it.
    """
    return (registry or default_registry()).create("planner", name, **options)


def get_motion_model(name: str, *, registry: Registry | None = None, **options: Any) -> MotionModel:
    """A new motion model ``name`` built with ``options``: parameters and errors as
    :func:`get_planner`'s."""
    return (registry or default_registry()).create("motion_model", name, **options)


def get_sensor_model(name: str, *, registry: Registry | None = None, **options: Any) -> SensorModel:
    """A new sensor model ``name`` built with ``options``: parameters and errors as
    :func:`get_planner`'s."""
    return (registry or default_registry()).create("sensor_model", name, **options)


def get_objective(name: str, *, registry: Registry | None = None, **options: Any) -> Objective:
    """An objective ``name`` built with ``options``: parameters and errors as
    :func:`get_planner`'s."""
    return (registry or default_registry()).create("objective", name, **options)
