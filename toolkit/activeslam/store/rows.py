"""Rows of the results store's ``runs`` table: an outcome as a row, and a row checked cell
by cell back into an outcome.

A stored cell that does not hold what its column is for (another program wrote it, a disk
damaged it) is a :class:`MalformedCell` naming the column, which the store reports as one
line, never a traceback from deep inside.
"""

from __future__ import annotations

import json
import math
from collections.abc import Callable, Mapping
from typing import Any

from .. import __version__
from ..metrics import COUNTS, METRICS
from ..observers import STANDARD_SERIES
from ..runs import Outcome, RunFailure, RunSpec, RunSummary, canonical_json
from .schema import columns_of


class MalformedCell(ValueError):
    """A stored cell that does not hold what its column is for."""


def row_of(outcome: Outcome, finished_at: str) -> dict[str, Any]:
    """The ``runs`` row of ``outcome`` (every column of the current schema)."""
    spec = outcome.spec
    row: dict[str, Any] = dict.fromkeys(columns_of("runs"))
    row.update(
        key=spec.key,
        params=canonical_json(spec.params()),
        scenario=spec.scenario,
        planner=spec.planner,
        options=canonical_json(dict(spec.options)),
        objective=spec.objective,
        steps=spec.steps,
        seed=spec.seed,
        seconds=outcome.seconds,
        worker=outcome.worker,
        version=__version__,
        finished_at=finished_at,
    )
    if isinstance(outcome, RunSummary):
        row.update(
            status="ok",
            final_trace=outcome.final_trace,
            final_trace_per_state=outcome.final_trace_per_state,
            final_objectives=canonical_json(outcome.final_objectives),
            states=outcome.states,
            trace_per_state=json.dumps(outcome.trace_per_state),
            decision_seconds=json.dumps(outcome.decision_seconds),
            nodes=json.dumps(outcome.nodes),
            regret=None if outcome.regret is None else json.dumps(outcome.regret),
            series=json.dumps(outcome.series) if outcome.series else None,
            **outcome.world_metrics(),
        )
    else:
        row.update(status="failed", error=outcome.error, traceback=outcome.traceback)
    return row


def _is_number(value: object) -> bool:
    """A finite number (what every number a run stores is); ``bool`` is none."""
    if not isinstance(value, int | float) or isinstance(value, bool):
        return False
    try:
        return math.isfinite(value)
    except OverflowError:  # an integer too large for a float
        return False


def _is_numbers(value: object) -> bool:
    return isinstance(value, list) and all(_is_number(v) for v in value)


def _is_objectives(value: object) -> bool:
    return isinstance(value, dict) and all(v is None or _is_number(v) for v in value.values())


def _is_text(value: object) -> bool:
    return isinstance(value, str)


def _is_count(value: object) -> bool:
    return isinstance(value, int) and not isinstance(value, bool)


def _is_counts(value: object) -> bool:
    return isinstance(value, list) and all(_is_count(v) for v in value)


def _is_records(value: object) -> bool:
    return isinstance(value, list) and all(isinstance(v, dict) for v in value)


def _is_table(value: object) -> bool:
    return isinstance(value, dict)


def _checked(value: Any, valid: Callable[[Any], bool], what: str, name: str) -> Any:
    """``value`` if it is ``what`` ``valid`` checks, else :class:`MalformedCell` naming it."""
    if not valid(value):
        raise MalformedCell(f"{name} is not {what}: {str(value)[:40]!r}")
    return value


def _json_cell(row: Mapping[str, Any], column: str, valid: Callable[[Any], bool], what: str) -> Any:
    """The JSON text of ``row[column]``, parsed and checked to be ``what``."""
    text = _checked(row[column], _is_text, "JSON text", column)
    return _checked(json.loads(text), valid, what, column)


PARAMS_FIELDS: dict[str, tuple[Callable[[Any], bool], str]] = {
    "scenario": (_is_text, "a name"),
    "planner": (_is_text, "a name"),
    "options": (_is_table, "a JSON object"),
    "objective": (_is_text, "a name"),
    "steps": (_is_count, "an integer"),
    "seed": (_is_count, "an integer"),
    "tables": (_is_table, "a JSON object"),
}
"""What each field of a stored run's ``params`` holds."""


def outcome_of(row: Mapping[str, Any]) -> Outcome:
    """The outcome a ``runs`` row holds, each cell checked to be what its column is for."""
    params = _json_cell(row, "params", _is_table, "a JSON object")
    for name, (valid, what) in PARAMS_FIELDS.items():
        _checked(params.get(name), valid, what, f"params.{name}")
    spec = RunSpec.from_params(params)
    status = _checked(row["status"], lambda s: s in {"ok", "failed"}, "ok or failed", "status")
    seconds = _checked(row["seconds"], _is_number, "a number", "seconds")
    worker = _checked(row["worker"], _is_text, "text", "worker")
    if status == "failed":
        return RunFailure(
            spec=spec,
            error=_checked(row["error"], _is_text, "text", "error"),
            traceback=_checked(row["traceback"], lambda t: t is None or _is_text(t), "text", "traceback")
            or "",
            seconds=seconds,
            worker=worker,
        )
    trace_per_state = _json_cell(row, "trace_per_state", _is_numbers, "a list of numbers")
    _checked(
        trace_per_state,
        lambda trace: 1 <= len(trace) <= spec.steps + 1,
        f"a list of 1 to {spec.steps + 1} numbers (steps 0 … n, n at most {spec.steps})",
        "trace_per_state",
    )
    return RunSummary(
        spec=spec,
        final_trace=_checked(row["final_trace"], _is_number, "a number", "final_trace"),
        final_trace_per_state=_checked(
            row["final_trace_per_state"], _is_number, "a number", "final_trace_per_state"
        ),
        trace_per_state=trace_per_state,
        decision_seconds=_json_cell(row, "decision_seconds", _is_numbers, "a list of numbers"),
        final_objectives=_json_cell(
            row, "final_objectives", _is_objectives, "an object of numbers or nulls by objective"
        ),
        states=_checked(row["states"], _is_count, "an integer", "states"),
        seconds=seconds,
        worker=worker,
        nodes=[] if row.get("nodes") is None else _json_cell(row, "nodes", _is_counts, "a list of counts"),
        regret=None if row.get("regret") is None else _json_cell(row, "regret", _is_records, "a list"),
        **{
            name: _optional(row, name, _is_count, "an integer")
            if name in COUNTS
            else _optional(row, name, _is_number, "a number")
            for name in METRICS
        },
        series=_series(row, len(trace_per_state) - 1),
    )


COUNT_SERIES = frozenset(kind.name for kind in STANDARD_SERIES if kind.kept and kind.dtype is int)
"""The kept series of counts (``dtype = int``: landmarks mapped, say), each entry a count of
at least 0; every other kept series holds numbers, ``null`` where one was not finite."""


def _series(row: Mapping[str, Any], last_step: int) -> dict[str, list[Any]]:
    """The ``series`` cell: an object of per-step series by name, each a list of one entry
    for each step ``0 … last_step`` the run ran (as its ``trace_per_state``: fewer than asked
    for where a travel budget, ``[run] max_distance``, ended it); ``{}`` for ``NULL``. A
    store of version 6 read without upgrading it has its one series in the
    ``mapped_per_step`` column instead."""
    if row.get("series") is not None:
        found = _json_cell(row, "series", _is_table, "a JSON object of series by name")
        prefix = "series."
    elif row.get("mapped_per_step") is not None:
        found = {"mapped_per_step": _json_cell(row, "mapped_per_step", lambda _: True, "JSON")}
        prefix = ""
    else:
        return {}

    def counts(value: object) -> bool:
        return (
            isinstance(value, list)
            and len(value) == last_step + 1
            and all(_is_count(v) and v >= 0 for v in value)
        )

    def numbers(value: object) -> bool:
        return (
            isinstance(value, list)
            and len(value) == last_step + 1
            and all(v is None or _is_number(v) for v in value)
        )

    span = f"(steps 0 … {last_step})"
    for name, values in found.items():
        if name in COUNT_SERIES:
            _checked(values, counts, f"a list of {last_step + 1} counts of at least 0 {span}", prefix + name)
        else:
            _checked(values, numbers, f"a list of {last_step + 1} numbers or nulls {span}", prefix + name)
    return dict(found)


def _optional(row: Mapping[str, Any], column: str, valid: Callable[[Any], bool], what: str) -> Any:
    """``row[column]`` checked to be ``what``, or ``None`` (``NULL``, or a column that a
    store read without upgrading it lacks)."""
    value = row.get(column)
    return None if value is None else _checked(value, valid, what, column)
