"""The keyword options of components: their declarations (:class:`Option`, on a
:class:`Configurable`) and the checks they run, each error naming the option."""

from __future__ import annotations

import inspect
import math
import re
import tomllib
from collections.abc import Collection, Mapping
from dataclasses import dataclass
from types import MappingProxyType
from typing import Any, ClassVar, overload

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigurationError


def real_number(
    name: str,
    value: Any,
    *,
    minimum: float | None = None,
    maximum: float | None = None,
    strictly_positive: bool = False,
) -> float:
    """``value`` as a finite float, or :class:`ConfigurationError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | float | np.integer | np.floating):
        raise ConfigurationError(f"{name} must be a number, got {value!r}")
    number = float(value)
    if not math.isfinite(number):
        raise ConfigurationError(f"{name} must be finite, got {value!r}")
    if strictly_positive and number <= 0.0:
        raise ConfigurationError(f"{name} must be positive, got {value!r}")
    if minimum is not None and number < minimum:
        raise ConfigurationError(f"{name} must be at least {minimum}, got {value!r}")
    if maximum is not None and number > maximum:
        raise ConfigurationError(f"{name} must be at most {maximum:.6g}, got {value!r}")
    return number


def integer(name: str, value: Any, *, minimum: int | None = None, maximum: int | None = None) -> int:
    """``value`` as an int (not a bool), or :class:`ConfigurationError` naming ``name``."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer):
        raise ConfigurationError(f"{name} must be an integer, got {value!r}")
    if minimum is not None and value < minimum:
        raise ConfigurationError(f"{name} must be at least {minimum}, got {value!r}")
    if maximum is not None and value > maximum:
        raise ConfigurationError(f"{name} must be at most {maximum:_}, got {value!r}")
    return int(value)


def boolean(name: str, value: Any) -> bool:
    """``value`` if it is ``True`` or ``False``, else :class:`ConfigurationError` naming
    ``name`` (neither ``0``/``1`` nor text is taken for one)."""
    if not isinstance(value, bool | np.bool_):
        raise ConfigurationError(f"{name} must be true or false, got {value!r}")
    return bool(value)


def real_array(
    name: str,
    value: Any,
    shape: tuple[int | None, ...],
    *,
    nonnegative: bool = False,
    positive: bool = False,
    magnitude: float | None = None,
    minimum: float | None = None,
) -> NDArray[np.float64]:
    """``value`` as a finite float array of ``shape`` (``None`` matches any length), each
    entry within ±``magnitude`` and at least ``minimum`` if given."""
    try:
        if not _all_numbers(value):
            raise ValueError("text and booleans are not numbers")
        array = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise ConfigurationError(f"{name} must be an array of numbers, got {value!r}") from None
    if (
        isinstance(value, str | bytes)
        or array.ndim != len(shape)
        or any(want is not None and got != want for got, want in zip(array.shape, shape, strict=True))
    ):
        wanted = "(" + ", ".join("any" if s is None else str(s) for s in shape) + ")"
        raise ConfigurationError(f"{name} must have shape {wanted}, got {value!r}")
    if not np.all(np.isfinite(array)):
        raise ConfigurationError(f"{name} must be finite, got {value!r}")
    if nonnegative and np.any(array < 0.0):
        raise ConfigurationError(f"{name} must be non-negative, got {value!r}")
    if positive and np.any(array <= 0.0):
        raise ConfigurationError(f"{name} must be positive, got {value!r}")
    if magnitude is not None and np.any(np.abs(array) > magnitude):
        raise ConfigurationError(f"{name} must lie within ±{magnitude:g}, got {value!r}")
    if minimum is not None and np.any(array < minimum):
        raise ConfigurationError(f"{name} must be at least {minimum:g}, got {value!r}")
    return array


def _all_numbers(value: Any) -> bool:
    """Whether ``value`` is a real number or nests only real numbers (NumPy would read the
    text ``"1.5"`` as 1.5 and a boolean as 0 or 1: neither is taken as a number)."""
    if isinstance(value, np.ndarray):
        return value.dtype.kind in "iuf" or (value.dtype == object and all(map(_all_numbers, value.flat)))
    if isinstance(value, list | tuple):
        return all(map(_all_numbers, value))
    return isinstance(value, int | float | np.integer | np.floating) and not isinstance(value, bool)


def parse_option(text: str) -> tuple[str, Any]:
    """``key=value`` from the command line; the value is read as TOML, else kept as text."""
    key, sep, raw = text.partition("=")
    key = key.strip()
    if not sep or not key:
        raise ConfigurationError(f"option must look like key=value, got {text!r}")
    try:
        value = tomllib.loads(f"value = {raw}")["value"]
    except tomllib.TOMLDecodeError:
        value = raw
    return key, value


def one_of(name: str, value: Any, choices: Collection[str] | Mapping[str, Any]) -> Any:
    """``value`` if it is one of ``choices`` (for a mapping, what it maps ``value`` to), else
    :class:`ConfigurationError` naming ``name`` and listing the choices."""
    if not isinstance(value, str) or value not in choices:
        raise ConfigurationError(f"{name} must be one of {', '.join(choices)}, got {value!r}")
    return choices[value] if isinstance(choices, Mapping) else value


REQUIRED: Any = inspect.Parameter.empty
"""The :attr:`Option.default` of an option that must be given."""

OPTION_KINDS = ("integer", "number", "boolean", "choice", "array", "objective", "any")
"""What an option holds; ``any`` is an option a factory takes without declaring it."""

_MARKUP = re.compile(r"``|:[a-z]+:`|\n")


@dataclass(frozen=True)
class Option:
    """One keyword option of a component, declared once: its kind, default, bounds or
    choices and one line of plain-text doc.

    The component's constructor checks the value with :meth:`check` (each error one line
    naming the option); ``activeslam plugins`` and its ``--json``, the docs' option tables
    and the registry's messages read the same declaration. Declared as a class attribute
    of a :class:`Configurable`, it takes the attribute's name, and the instance's
    attribute holds the checked value.

    A default of ``None`` means "unset": ``None`` is then accepted, and the doc says what
    the component does without a value.
    """

    kind: str
    """One of :data:`OPTION_KINDS`."""
    default: Any = REQUIRED
    """The value used when the option is not given; :data:`REQUIRED` when it must be."""
    doc: str = ""
    """One line of plain text (no reST markup)."""
    minimum: float | None = None
    """Smallest value (``integer``, ``number``; each entry of an ``array``)."""
    maximum: float | None = None
    """Largest value (``integer``, ``number``)."""
    positive: bool = False
    """Strictly above zero (``number``; each entry of an ``array``)."""
    nonnegative: bool = False
    """Each entry at least zero (``array``)."""
    magnitude: float | None = None
    """Each entry within ± this (``array``)."""
    shape: tuple[int | None, ...] | None = None
    """The shape of an ``array`` (``None`` for an axis of any length)."""
    choices: tuple[str, ...] | Mapping[str, Any] = ()
    """The names a ``choice`` takes; for a mapping, the component gets what a name maps to."""
    name: str = ""
    """The option's keyword (given, or taken from the attribute it is declared as)."""

    def __post_init__(self) -> None:
        if self.kind not in OPTION_KINDS:
            raise ValueError(f"option kind must be one of {', '.join(OPTION_KINDS)}, got {self.kind!r}")
        if _MARKUP.search(self.doc) or (self.kind != "any" and not self.doc.strip()):
            raise ValueError(
                f"option {self.name or '?'}: doc must be one line of plain text, got {self.doc!r}"
            )
        if (self.kind == "choice") != bool(self.choices):
            raise ValueError(f"option {self.name or '?'}: choices are for (and needed by) a choice")
        if (self.kind == "array") != (self.shape is not None):
            raise ValueError(f"option {self.name or '?'}: a shape is for (and needed by) an array")

    def __set_name__(self, owner: type, name: str) -> None:
        if self.name and self.name != name:
            raise ValueError(f"option {self.name!r} is declared as {owner.__name__}.{name}")
        object.__setattr__(self, "name", name)

    @overload
    def __get__(self, instance: None, owner: type) -> Option: ...
    @overload
    def __get__(self, instance: object, owner: type) -> Any: ...

    def __get__(self, instance: object | None, owner: type) -> Any:
        """The declaration, read from the class; the checked value, read from an instance."""
        if instance is None:
            return self
        try:
            return vars(instance)[self.name]
        except KeyError:
            raise AttributeError(f"option {self.name!r} of {owner.__name__} was never set") from None

    def __set__(self, instance: object, value: Any) -> None:
        """Keep ``value`` on ``instance`` (:class:`Configurable` sets it checked)."""
        vars(instance)[self.name] = value

    @property
    def required(self) -> bool:
        """Whether the option has no default."""
        return self.default is REQUIRED

    def check(self, value: Any, name: str | None = None) -> Any:
        """``value`` checked and converted (an ``array`` as a read-only float array, a
        mapped ``choice`` as what it maps to), or :class:`ConfigurationError` naming the
        option (or ``name``: where the value was given, a file's field or a flag, when one
        declaration bounds several)."""
        name = self.name if name is None else name
        if value is None and self.default is None:
            return None
        if self.kind == "integer":
            bounds = {"minimum": _whole(self.minimum), "maximum": _whole(self.maximum)}
            return integer(name, value, **bounds)
        if self.kind == "number":
            return real_number(
                name, value, minimum=self.minimum, maximum=self.maximum, strictly_positive=self.positive
            )
        if self.kind == "boolean":
            return boolean(name, value)
        if self.kind == "choice":
            return one_of(name, value, self.choices)
        if self.kind == "array":
            assert self.shape is not None
            array = real_array(
                name,
                value,
                self.shape,
                nonnegative=self.nonnegative,
                positive=self.positive,
                magnitude=self.magnitude,
                minimum=self.minimum,
            )
            array.flags.writeable = False
            return array
        if self.kind == "objective":
            from .planning import Objective

            if not isinstance(value, Objective):
                raise ConfigurationError(
                    f"{name} must be an Objective (resolve a name with activeslam.get_objective), "
                    f"got {value!r}"
                )
        return value

    def describe(self) -> str:
        """What the option takes, in a few words: ``integer ≥ 1``, ``one of grid, none``,
        ``2 numbers, each from 0 to 1000``."""
        if self.kind in ("choice", "boolean", "objective", "any"):
            text = {
                "choice": f"one of {', '.join(self.choices)}",
                "boolean": "true or false",
                "objective": "an objective's name",
                "any": "",
            }[self.kind]
        elif self.kind == "array":
            assert self.shape is not None
            if len(self.shape) == 1 and self.shape[0] is not None:
                what = f"{self.shape[0]} numbers"
            else:
                what = (
                    "array of numbers, shape ("
                    + ", ".join("any" if n is None else str(n) for n in self.shape)
                    + ")"
                )
            bounds = self._bounds()
            text = f"{what}, each {bounds}" if bounds else what
        else:
            text = " ".join([self.kind, self._bounds()]).strip()
        return text + (", or unset" if self.default is None and text else "")

    def _bounds(self) -> str:
        """The bounds in words: ``> 0``, ``≥ 1``, ``from 0 to 1000``, ``> 0, ≤ 6.28319``."""
        low = ""
        if self.minimum is not None and (self.minimum > 0 or not self.positive):
            low = f"≥ {self.minimum:g}"
        elif self.positive:
            low = "> 0"
        elif self.nonnegative:
            low = "≥ 0"
        high = ""
        if self.maximum is not None:
            high = f"≤ {self.maximum:g}"
        elif self.magnitude is not None:
            high = f"≤ {self.magnitude:g}" if low else f"within ±{self.magnitude:g}"
        if low.startswith("≥") and high.startswith("≤"):
            return f"from {low[2:]} to {high[2:]}"
        return ", ".join(part for part in (low, high) if part)

    def constraints(self) -> dict[str, Any]:
        """The declaration's kind and bounds or choices, for machines (``plugins --json``)."""
        found: dict[str, Any] = {"type": self.kind}
        for key in ("minimum", "maximum", "magnitude"):
            if getattr(self, key) is not None:
                found[key] = getattr(self, key)
        for key in ("positive", "nonnegative"):
            if getattr(self, key):
                found[key] = True
        if self.shape is not None:
            found["shape"] = list(self.shape)
        if self.choices:
            found["choices"] = list(self.choices)
        if self.default is None:
            found["nullable"] = True
        return found


def _whole(bound: float | None) -> int | None:
    return None if bound is None else int(bound)


class Configurable:
    """A component whose keyword options are :class:`Option` attributes of its class.

    The constructor takes exactly the declared options, as keywords, checks each with its
    declaration and sets it on the instance, then calls :meth:`__post_init__` for what the
    options imply. ``declared_options`` holds the declarations (a subclass's own first,
    then its bases'), and the class's signature is generated from them, so the registry's
    "it takes: …" messages and ``help()`` name them.
    """

    declared_options: ClassVar[Mapping[str, Option]] = MappingProxyType({})
    __signature__: ClassVar[inspect.Signature | None]

    def __init_subclass__(cls, **kwargs: Any) -> None:
        super().__init_subclass__(**kwargs)
        found: dict[str, Option] = {}
        for owner in cls.__mro__:
            for name, value in vars(owner).items():
                if isinstance(value, Option):
                    found.setdefault(name, value)
        cls.declared_options = MappingProxyType(found)
        # a subclass with a constructor of its own is described by that constructor
        cls.__signature__ = (
            inspect.Signature(
                [
                    inspect.Parameter(o.name, inspect.Parameter.KEYWORD_ONLY, default=o.default)
                    for o in found.values()
                ]
            )
            if cls.__init__ is Configurable.__init__
            else None
        )

    def __init__(self, **options: Any) -> None:
        declared = self.declared_options
        unknown = [name for name in options if name not in declared]
        if unknown:
            raise TypeError(f"{type(self).__name__}() got an unexpected keyword argument {unknown[0]!r}")
        for name, option in declared.items():
            if option.required and name not in options:
                raise TypeError(f"missing a required argument: {name!r}")
            setattr(self, name, option.check(options.get(name, option.default)))
        self.__post_init__()

    def __post_init__(self) -> None:
        """What the options imply, once they are set (nothing, unless a subclass says)."""


ANIMATION_FPS = Option("integer", 8, "Frames per second.", minimum=1, maximum=100, name="fps")
"""``fps`` of :func:`activeslam.plot.animate`, and ``activeslam animate --fps``."""
ANIMATION_DPI = Option(
    "number", 80.0, "Dots per inch of the 8.6 x 5.6 in frames.", minimum=10.0, maximum=300.0, name="dpi"
)
"""``dpi`` of :func:`activeslam.plot.animate`, and ``activeslam animate --dpi``: from 86 × 56
pixels a frame to 2580 × 1680, every frame held in memory until the file is written."""
