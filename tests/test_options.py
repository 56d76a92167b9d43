"""Options are declared once per component: the declaration checks the value, fills in the
default, and is what listings, the registry's messages and the docs read; a factory that
declares nothing gets its options from its signature."""

from __future__ import annotations

import inspect
import re

import numpy as np
import pytest

from activeslam import ConfigurationError, PlannerCapabilities, PlannerSpec, Registry, get_plugin_manager
from activeslam.options import Configurable, Option, one_of
from activeslam.registry import DEFAULT_OBJECTIVE
from activeslam.specs import REQUIRED, factory_options

REGISTRY = Registry(get_plugin_manager(autoload=False))


class Sweeper(Configurable):
    """A declared component: two options of its own and one inherited."""

    name = "sweeper"
    width = Option("integer", 3, "Sequences kept at each depth.", minimum=1)
    mode = Option("choice", "fast", "How it sweeps.", choices={"fast": 1, "slow": 2})

    def __post_init__(self) -> None:
        self.cells = self.width * self.mode


class WideSweeper(Sweeper):
    turns = Option("boolean", False, "Whether it turns at the ends.")


def undeclared(width=3, *, objective):
    """A factory that declares nothing (a third party's function)."""
    return (width, objective)


class OwnConstructor(Sweeper):
    """A subclass with a constructor of its own, taking one option more than it declares."""

    def __init__(self, width=5, extra="x"):
        super().__init__(width=width)
        self.extra = extra


def test_a_declared_component_checks_sets_and_derives_its_options():
    sweeper = Sweeper(width=4, mode="slow")
    assert (sweeper.width, sweeper.mode, sweeper.cells) == (4, 2, 8)  # a mapped choice: what it maps to
    assert Sweeper().cells == 3
    with pytest.raises(ConfigurationError, match="width must be at least 1, got 0"):
        Sweeper(width=0)
    with pytest.raises(ConfigurationError, match="mode must be one of fast, slow, got 'medium'"):
        Sweeper(mode="medium")
    with pytest.raises(TypeError, match="unexpected keyword argument 'height'"):
        Sweeper(height=2)


def test_declarations_are_inherited_own_first_and_give_the_signature():
    assert list(WideSweeper.declared_options) == ["turns", "width", "mode"]
    assert str(inspect.signature(WideSweeper)) == "(*, turns=False, width=3, mode='fast')"
    assert WideSweeper.width is Sweeper.declared_options["width"]  # read from the class: the declaration
    assert [o.name for o in factory_options(WideSweeper)] == ["turns", "width", "mode"]


def test_a_factory_that_declares_nothing_gets_its_options_from_its_signature():
    width, objective = factory_options(undeclared)
    assert (width.name, width.kind, width.default, width.doc) == ("width", "any", 3, "")
    assert objective.required
    assert objective.default is REQUIRED
    assert width.describe() == ""
    assert width.check("anything") == "anything"
    spec = PlannerSpec("undeclared", undeclared, "declares nothing", PlannerCapabilities(uses_objective=True))
    assert [o.default for o in REGISTRY.options(spec)] == [3, DEFAULT_OBJECTIVE]  # the registry fills it in
    with pytest.raises(ConfigurationError, match=r"'height'; it takes: width, objective"):
        REGISTRY.build(spec, height=2)


def test_a_subclass_with_its_own_constructor_is_described_by_it():
    assert str(inspect.signature(OwnConstructor)) == "(width=5, extra='x')"
    width, extra = factory_options(OwnConstructor)
    assert (width.kind, width.default, width.doc) == ("integer", 5, "Sequences kept at each depth.")
    assert (extra.kind, extra.default) == ("any", "x")
    assert OwnConstructor(width=2).cells == 2


@pytest.mark.parametrize(
    ("declare", "message"),
    [
        (lambda: Option("integer", 1, "Two\nlines."), "one line of plain text"),
        (lambda: Option("integer", 1, "A ``literal``."), "one line of plain text"),
        (lambda: Option("integer", 1, "One of :data:`X`."), "one line of plain text"),
        (lambda: Option("integer", 1), "one line of plain text"),
        (lambda: Option("text", 1, "A kind that is not one."), "kind must be one of"),
        (lambda: Option("choice", "a", "No choices."), "choices"),
        (lambda: Option("array", (1.0,), "No shape."), "shape"),
    ],
)
def test_a_declaration_is_checked_when_made(declare, message):
    with pytest.raises(ValueError, match=message):
        declare()


def test_an_unset_default_accepts_none_and_says_so():
    option = Option("number", None, "A distance [m]; unset: none.", positive=True, name="reach")
    assert option.check(None) is None
    assert option.describe() == "number > 0, or unset"
    assert option.constraints() == {"type": "number", "positive": True, "nullable": True}
    assert Option("number", 1.0, "A number.", positive=True, name="x").check(2) == 2.0
    with pytest.raises(ConfigurationError, match="x must be a number"):
        Option("number", 1.0, "A number.", name="x").check(None)  # None only where the default is


def test_an_array_option_is_checked_and_read_only():
    option = Option("array", (0.1, 0.2), "Two noises.", shape=(2,), minimum=1e-6, magnitude=10.0, name="std")
    value = option.check([0.5, 1.0])
    assert isinstance(value, np.ndarray)
    assert not value.flags.writeable
    assert option.describe() == "2 numbers, each from 1e-06 to 10"
    with pytest.raises(ConfigurationError, match="std must be at least 1e-06"):
        option.check([0.0, 1.0])


def test_one_helper_says_must_be_one_of():
    assert one_of("virtual", "grid", ("grid", "none")) == "grid"
    with pytest.raises(ConfigurationError, match="virtual must be one of grid, none, got 3"):
        one_of("virtual", 3, ("grid", "none"))


@pytest.mark.parametrize("entry", REGISTRY.listing(), ids=lambda e: f"{e.kind}-{e.spec.name}")
def test_every_built_in_option_is_declared_with_a_whole_plain_doc(entry):
    for option in REGISTRY.options(entry.spec):
        assert option.kind != "any", f"{entry.spec.name}: {option.name} is not declared"
        assert option.doc.endswith((".", ")"))
        assert not re.search(r"``|:[a-z]+:`", option.doc)
        if not option.required and option.kind != "objective":  # that default is the registry's name
            option.check(option.default)  # a default its own declaration refuses would fail every build
