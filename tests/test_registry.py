"""The plugin registry: built-ins through the hooks, entry points, clear lookup errors."""

from __future__ import annotations

import pickle
import textwrap

import pluggy
import pytest

from activeslam import (
    ConfigurationError,
    PlannerSpec,
    Registry,
    UnknownComponentError,
    get_plugin_manager,
    hookimpl,
)
from activeslam.errors import SearchTooLargeError
from activeslam.registry import BUILT_IN, DEFAULT_PLUGINS

FAKE_PLUGIN = textwrap.dedent(
    """
    from activeslam import PlannerSpec, hookimpl
    from activeslam_plugins.planners import Circular


    class Straight(Circular):
        name = "straight_ahead"


    @hookimpl
    def activeslam_register_planners():
        return [PlannerSpec("straight_ahead", Straight, "a third party's planner")]
    """
)


@pytest.fixture
def installed_fake_plugin(tmp_path, monkeypatch):
    """A distribution ``fake-activeslam-plugin 1.2`` with an ``activeslam`` entry point."""
    (tmp_path / "fake_activeslam_plugin.py").write_text(FAKE_PLUGIN)
    info = tmp_path / "fake_activeslam_plugin-1.2.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: fake-activeslam-plugin\nVersion: 1.2\n")
    (info / "entry_points.txt").write_text("[activeslam]\nfake = fake_activeslam_plugin\n")
    monkeypatch.syspath_prepend(str(tmp_path))
    return "fake-activeslam-plugin 1.2"


def test_built_ins_register_through_the_hooks():
    registry = Registry(get_plugin_manager(autoload=False))
    names = {(e.kind, e.spec.name) for e in registry.listing()}
    assert {("motion_model", "unicycle"), ("sensor_model", "range_bearing"), ("planner", "circular")} <= names
    assert all(e.origin == BUILT_IN for e in registry.listing())
    manager = registry.manager
    assert all(manager.get_plugin(path) is not None for path in DEFAULT_PLUGINS)


def test_an_entry_point_plugin_shows_up_with_its_distribution(installed_fake_plugin):
    registry = Registry(get_plugin_manager(autoload=True))
    entry = registry.components("planner")["straight_ahead"]
    assert entry.origin == installed_fake_plugin
    assert registry.create("planner", "straight_ahead").name == "straight_ahead"


def test_autoload_is_off_when_disabled(installed_fake_plugin, monkeypatch):
    monkeypatch.setenv("ACTIVESLAM_DISABLE_PLUGIN_AUTOLOAD", "1")
    assert "straight_ahead" not in Registry(get_plugin_manager()).components("planner")


def test_unknown_names_list_the_known_ones():
    registry = Registry(get_plugin_manager(autoload=False))
    with pytest.raises(UnknownComponentError, match=r"unknown planner 'greedyy'; known: .*circular"):
        registry.create("planner", "greedyy")
    with pytest.raises(ConfigurationError, match="unknown component kind 'robot'"):
        registry.components("robot")


def test_options_are_checked_against_the_factory():
    registry = Registry(get_plugin_manager(autoload=False))
    with pytest.raises(ConfigurationError, match=r"planner 'circular'.*'radius'.*it takes: index"):
        registry.create("planner", "circular", radius=3)
    with pytest.raises(ConfigurationError, match="planner 'circular': index must be an integer"):
        registry.create("planner", "circular", index="left")


class Misspelt:
    @hookimpl
    def activeslam_register_planner(self):  # missing the final "s"
        return []


def test_a_misspelt_hook_fails_loudly():
    manager = get_plugin_manager(autoload=False)
    manager.register(Misspelt())
    with pytest.raises(pluggy.PluginValidationError):
        manager.check_pending()


class Duplicate:
    @hookimpl
    def activeslam_register_planners(self):
        from activeslam_plugins.planners import Circular

        return [PlannerSpec("circular", Circular, "a second circular")]


class WrongReturn:
    @hookimpl
    def activeslam_register_planners(self):
        return ["circular"]


def test_a_name_registered_twice_is_an_error():
    manager = get_plugin_manager(autoload=False)
    manager.register(Duplicate(), name="duplicate")
    with pytest.raises(ConfigurationError, match="'circular' is registered twice"):
        Registry(manager)


def test_a_hook_returning_the_wrong_type_is_an_error():
    manager = get_plugin_manager(autoload=False)
    manager.register(WrongReturn(), name="wrong")
    with pytest.raises(ConfigurationError, match=r"plugin 'wrong'.*must return a list of PlannerSpec"):
        Registry(manager)


@pytest.mark.parametrize(
    ("name", "description", "message"),
    [("Bad Name", "ok", "lower-case"), ("ok", "", "one line"), ("ok", "two\nlines", "one line")],
)
def test_specs_validate_themselves(name, description, message):
    from activeslam_plugins.planners import Circular

    with pytest.raises(ValueError, match=message):
        PlannerSpec(name, Circular, description)


@pytest.mark.parametrize(
    "error",
    [
        UnknownComponentError("planner", "nope", ["greedy", "nstep"]),
        SearchTooLargeError(10**9, 10**6, 7, 11),
    ],
)
def test_errors_with_fields_cross_a_process_pool(error):
    """A worker's error is pickled back to the parent: it must come back whole."""
    again = pickle.loads(pickle.dumps(error))
    assert type(again) is type(error)
    assert str(again) == str(error)
    assert vars(again) == vars(error)
