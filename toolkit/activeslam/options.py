"""Checks for the keyword options of components; each error names the option."""

from __future__ import annotations

import math
import tomllib
from typing import Any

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
) -> NDArray[np.float64]:
    """``value`` as a finite float array of ``shape`` (``None`` matches any length), each
    entry within ±``magnitude`` if given."""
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
