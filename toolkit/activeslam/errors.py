"""Exceptions raised for bad input; each message names what was wrong."""

from __future__ import annotations


class ActiveSlamError(Exception):
    """Base class of every error that activeslam raises on purpose."""


class ConfigurationError(ActiveSlamError, ValueError):
    """A component got an option it cannot use (wrong type, range or name)."""


class ScenarioError(ConfigurationError):
    """A scenario file or table is invalid; the message names file and field."""


class ObservationError(ActiveSlamError, ValueError):
    """An observation handed to the filter is malformed; the filter is unchanged."""


class ControlError(ActiveSlamError, ValueError):
    """A control handed to a model or filter is malformed; nothing was changed."""


class FilterError(ActiveSlamError, ArithmeticError):
    """A filter step would leave an invalid estimate (not finite, not symmetric or not
    positive semi-definite); the filter is unchanged."""


class UnknownComponentError(ConfigurationError, LookupError):
    """No plugin registered a component of that kind under that name."""

    def __init__(self, kind: str, name: str, known: list[str]) -> None:
        listing = ", ".join(sorted(known)) or "none"
        super().__init__(f"unknown {kind.replace('_', ' ')} {name!r}; known: {listing}")
        self.kind = kind
        self.name = name
        self.known = sorted(known)

    def __reduce__(self) -> tuple[type, tuple[str, str, list[str]]]:
        """Rebuilt from its fields, so that it crosses a process pool."""
        return type(self), (self.kind, self.name, self.known)


class SearchTooLargeError(ConfigurationError):
    """An exhaustive search would evaluate more tree nodes than its ``max_nodes`` allows.

    Raised before any node is evaluated, so a refused search costs nothing.
    """

    def __init__(self, nodes: int, max_nodes: int, controls: int, horizon: int) -> None:
        super().__init__(
            f"an exhaustive search of {controls}^{horizon} control sequences evaluates {nodes:.3g} nodes, "
            f"over the limit max_nodes = {max_nodes:.3g}; shorten the search (--steps-left, or a "
            f"fixed-horizon planner such as hybrid with -o horizon=N) or raise the limit (-o max_nodes=…)"
        )
        self.nodes = nodes
        self.max_nodes = max_nodes
        self.controls = controls
        self.horizon = horizon

    def __reduce__(self) -> tuple[type, tuple[int, int, int, int]]:
        """Rebuilt from its fields, so that it crosses a process pool."""
        return type(self), (self.nodes, self.max_nodes, self.controls, self.horizon)


class SweepError(ConfigurationError):
    """A sweep file or table is invalid; the message names file and field."""


class StoreError(ActiveSlamError):
    """A results store cannot be used (missing, not a store, another schema version)."""


class ExecutorError(ActiveSlamError):
    """The executor running a study failed (a cluster that cannot be reached or went away).

    Every run finished before it is stored; running the study again resumes it.
    """


class ActiveSlamWarning(UserWarning):
    """Something that works but costs more than it should say nothing of: the kernels
    compiled just in time, a virtual grid of many points. ``activeslam`` shows each as one
    line on stderr (under ``--json``, in its one JSON line there)."""
