"""Fuzz of the command line: valid scenario files, sweep files and results stores, mutated
(values of other types, NaN, ±inf, huge and negative numbers, missing, extra and renamed
keys, truncated text, flipped bytes, dropped tables, garbled rows), and valid command
lines with a flag's value replaced (numbers at and beyond the bounds each flag declares,
text that is no number, paths that cannot be written), run through ``activeslam`` in
process. Every outcome is a success, or a one-line error (one JSON object under
``--json``) naming the file or flag, with exit code 2 (a sweep that stored failed runs:
exit code 1, and one line saying so), after any warnings (one line each; under ``--json``
inside the one JSON line); a refused store is unchanged.

Cases per test: ``QUICK_EXAMPLES`` by default, more under hypothesis's ``ci`` profile and
several thousand in all under the ``thorough`` one (``ACTIVESLAM_HYPOTHESIS_PROFILE=thorough``,
see the README's test section).
"""

from __future__ import annotations

import contextlib
import copy
import datetime as dt
import io
import json
import math
import shutil
import sqlite3
import tempfile
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import pytest
import tomli_w
from hypothesis import HealthCheck, event, given, settings
from hypothesis import strategies as st

from activeslam.association import (
    DEFAULT_GATE_AUGMENT,
    DEFAULT_GATE_PROBABILITY,
    DEFAULT_GATE_REJECT,
    METHODS,
)
from activeslam.cli import main
from activeslam.ekf import UPDATES
from activeslam.scenario import builtin_scenarios, load_scenario
from activeslam.sweepfile import builtin_sweep_tables
from helpers import hypothesis_profile

QUICK_EXAMPLES = 15
"""Cases per fuzz test under the default (``dev``) profile: seconds in all."""
FUZZ_EXAMPLES = {"ci": 40, "thorough": 2000}
"""Cases per fuzz test by hypothesis profile (three tests: 6000 under ``thorough``)."""
EXAMPLES = FUZZ_EXAMPLES.get(hypothesis_profile(), QUICK_EXAMPLES)

fuzz = settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.function_scoped_fixture],
)

SHRUNK_SWEEP = {"seeds": 1, "steps": [2]}
"""The built-in ``table1`` sweep's fields replaced so that its 6 runs take milliseconds."""

Place = tuple[str | int, ...]
"""Where a value sits in a document: its keys and list indices from the top."""


# --- values and documents -----------------------------------------------------------------

HOSTILE_VALUES = st.one_of(
    st.sampled_from([0, -1, -(2**63), 2**63, 2**64, 10**30, 1e300, -1e300, 1e-300, 0.0, -0.0]),
    st.sampled_from([math.nan, math.inf, -math.inf]),
    st.integers(min_value=-3, max_value=3),
    st.floats(min_value=-10, max_value=10),
    st.floats(),  # any double: subnormal, huge, NaN, ±inf
    st.sampled_from([1e-9, 1e-12, 1e3, 1e6, 1e12, 2 * math.pi, 7.0]),  # the documented limits
    st.booleans(),
    st.text(max_size=8),
    st.sampled_from([[], [[]], {}, {"x": 1}, [{"x": 1}], [1, "a"], [math.nan, math.nan]]),
    st.just(dt.datetime(2020, 1, 1, 12, 0)),
    st.just(dt.date(2020, 1, 1)),
).map(copy.deepcopy)
"""What a field is replaced with: every TOML type, and numbers at and past every limit.
Whole numbers stay small or far out of range, so no mutation asks for a long run. Each
value is a copy (later mutations change it in place)."""


SCALES = [-1.0, 0.0, 1e-6, 0.5, 2.0, 10.0, 1e3, 1e6]
"""What a real number is multiplied by (integers are left alone: a count of seeds or steps
scaled up would ask for a long study)."""


def paths_of(value: Any, prefix: Place = ()) -> Iterator[Place]:
    """Every place inside ``value`` (a table or list), depth first."""
    items = value.items() if isinstance(value, dict) else enumerate(value) if isinstance(value, list) else ()
    for key, inner in items:
        yield (*prefix, key)
        yield from paths_of(inner, (*prefix, key))


def parent_of(document: Any, path: Place) -> Any:
    for key in path[:-1]:
        document = document[key]
    return document


@st.composite
def mutated(draw: st.DrawFn, document: dict[str, Any], max_mutations: int = 3) -> dict[str, Any]:
    """``document`` with one to ``max_mutations`` places replaced, deleted, renamed, scaled
    (a real number), or with an unknown key added."""
    document = copy.deepcopy(document)
    for _ in range(draw(st.sampled_from([1, 1, *range(2, max_mutations + 1)]))):
        places = list(paths_of(document))
        if not places:
            document[draw(st.text(min_size=1, max_size=8))] = draw(HOSTILE_VALUES)
            continue
        path = draw(st.sampled_from(places))
        parent, key = parent_of(document, path), path[-1]
        kinds = ["replace", "replace", "delete", "add", "rename"]
        if isinstance(parent[key], float):
            kinds.append("scale")
        kind = draw(st.sampled_from(kinds))
        if kind == "scale":  # a real number moved, often to one that is still valid
            parent[key] *= draw(st.sampled_from(SCALES))
        elif kind == "replace":
            parent[key] = draw(HOSTILE_VALUES)
        elif kind == "delete":
            del parent[key]
        elif isinstance(parent, dict):
            name = draw(st.one_of(st.text(min_size=1, max_size=8), st.just(f"{key}_")))
            if kind == "rename":
                parent[name] = parent.pop(key)
            else:
                parent.setdefault(name, draw(HOSTILE_VALUES))
        else:  # in a list: add is an append, rename a swap with the first entry
            if kind == "add":
                parent.append(draw(HOSTILE_VALUES))
            else:
                parent[0], parent[key] = parent[key], parent[0]
    return document


@st.composite
def file_bytes(draw: st.DrawFn, document: dict[str, Any]) -> bytes:
    """A TOML file of ``document`` mutated (three times in four), or of it unchanged then
    cut short or with a byte replaced (invalid UTF-8 included)."""
    kind = draw(st.sampled_from(["tables", "tables", "tables", "truncate", "byte"]))
    if kind == "tables":
        return tomli_w.dumps(draw(mutated(document))).encode()
    data = tomli_w.dumps(document).encode()
    position = draw(st.integers(0, len(data) - 1))
    if kind == "truncate":
        return data[:position]
    return data[:position] + bytes([draw(st.integers(0, 255))]) + data[position + 1 :]


# --- running the command ------------------------------------------------------------------


@dataclass(frozen=True)
class CliResult:
    """One run of the command: its arguments, exit code, stdout and stderr."""

    argv: tuple[str, ...]
    code: int
    out: str
    err: str


def run_cli(*argv: str | Path) -> CliResult:
    """``activeslam ARGV`` in this process, with its exit code and what it printed."""
    args = tuple(str(a) for a in argv)
    out, err = io.StringIO(), io.StringIO()
    with contextlib.redirect_stdout(out), contextlib.redirect_stderr(err):
        try:
            code = main(list(args))
        except SystemExit as exc:
            code = exc.code if isinstance(exc.code, int) else 1
    return CliResult(args, code, out.getvalue(), err.getvalue())


def strict_json(text: str) -> Any:
    """``text`` parsed as JSON without NaN or ±Infinity (which strict JSON lacks)."""

    def refuse(constant: str) -> Any:
        raise AssertionError(f"not strict JSON: {constant}")

    return json.loads(text, parse_constant=refuse)


def check(result: CliResult, *, names: str) -> None:
    """A success (strict JSON under ``--json``; on stderr nothing, or its warnings: one line
    each, one JSON line under ``--json``), or exit code 2 with one line on stderr that names
    ``names`` (one JSON object under ``--json``), or for a sweep that stored failed runs exit
    code 1 with its result and one line saying so; no traceback."""
    command, as_json = result.argv[0], "--json" in result.argv
    event(f"{command} exit {result.code}")
    assert "Traceback" not in result.out + result.err, result
    lines = result.err.splitlines()
    if result.code == 0:
        if as_json:
            strict_json(result.out)
            assert not lines or (len(lines) == 1 and set(strict_json(lines[0])) == {"warnings", "command"})
        else:
            assert all(line.startswith(f"activeslam {command}: warning: ") for line in lines), result
        return
    assert result.code == 2 or (command == "sweep" and result.code == 1), result
    if not as_json:  # the warnings said as they came (one line each), then the one line
        warned = f"activeslam {command}: warning: "
        lines = [line for line in lines if not line.startswith(warned)]
    assert len(lines) == 1, result
    if as_json:
        error = strict_json(lines[0])
        assert error.keys() - {"warnings"} == {"error", "command", "exit_code"}, result
        assert (error["command"], error["exit_code"]) == (command, result.code), result
        message = error["error"]
    else:
        status = "error: " if result.code == 2 else ""
        assert lines[0].startswith(f"activeslam {command}: {status}"), result
        message = lines[0]
    if result.code == 1:
        assert "runs are stored as failed" in message, result
        if as_json:
            strict_json(result.out)
        return
    assert names in message, result


def snapshot(folder: Path) -> dict[str, bytes]:
    """Every file of ``folder`` with its bytes."""
    return {p.name: p.read_bytes() for p in sorted(folder.iterdir())}


def changes(before: dict[str, bytes], after: dict[str, bytes]) -> list[str]:
    """What differs between two snapshots: files made or removed, the first offsets of
    changed bytes (18 and 19 of an SQLite file: its journal mode)."""
    found = [f"{name}: made" for name in after.keys() - before.keys()]
    found += [f"{name}: removed" for name in before.keys() - after.keys()]
    for name in before.keys() & after.keys():
        old, new = before[name], after[name]
        if old != new:
            offsets = [i for i, (a, b) in enumerate(zip(old, new, strict=False)) if a != b][:8]
            found.append(f"{name}: {len(old)} -> {len(new)} bytes, differing at {offsets}")
    return found


# --- scenario files -----------------------------------------------------------------------

SCENARIOS = {name: dict(load_scenario(name).document) for name in builtin_scenarios()}
SCENARIO_COMMANDS = [("simulate", "--steps", "3"), ("plan", "--steps-left", "2")]
ASSOCIATION_GATES = {
    "gate_reject": DEFAULT_GATE_REJECT,
    "gate_augment": DEFAULT_GATE_AUGMENT,
    "gate_probability": DEFAULT_GATE_PROBABILITY,
}
"""Every field of ``[association]`` but its method, written out for the mutations to reach."""
PLANNERS = [
    ("greedy",),
    ("circular",),
    ("hybrid", "-o", "horizon=2"),
    ("greedy", "--objective", "logdet"),
    ("explore", "-o", "horizon=2"),
    ("lawnmower",),
    ("active", "-o", "path_length=3", "-o", "replan_every=2"),
    ("waypoints",),
]
"""Planners a fuzzed scenario is run with: the one-step search, a fixed path, a two-step
look-ahead, the log-det objective (``-Infinity`` for a singular covariance), the three
that read the world's ``[world]`` table (its bounds and prior): a two-step ``explore``,
``lawnmower`` and ``active`` with short paths; and ``waypoints``, which reads ``[route]``
and steers a self-steering vehicle (``bicycle``) within the box of controls."""


@st.composite
def scenario_case(draw: st.DrawFn) -> tuple[bytes, tuple[str, ...], bool]:
    document = SCENARIOS[draw(st.sampled_from(sorted(SCENARIOS)))]
    if draw(st.booleans()):  # the filter's settings too, for the mutations to reach them
        settings = {"update": draw(st.sampled_from(UPDATES)), "iterations": draw(st.integers(1, 5))}
        document = {**document, "filter": settings}
    if draw(st.booleans()):  # the association's settings and the sensor's clutter, likewise
        association = {"method": draw(st.sampled_from(METHODS)), **ASSOCIATION_GATES}
        sensor = dict(document["sensor"])
        if "max_range" in sensor:  # false alarms need a range to be uniform in
            sensor |= {"clutter_rate": draw(st.sampled_from([0.0, 0.5, 2.0])), "detection_probability": 0.9}
        document = {**document, "association": association, "sensor": sensor}
    command, *steps = draw(st.sampled_from(SCENARIO_COMMANDS))
    planner, *options = draw(st.sampled_from(PLANNERS))
    return draw(file_bytes(document)), (command, "--planner", planner, *options, *steps), draw(st.booleans())


@fuzz
@given(scenario_case())
def test_mutated_scenario_files_give_a_result_or_one_line(case):
    data, (command, *options), as_json = case
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "world.toml"
        path.write_bytes(data)
        check(run_cli(command, path, *options, *(["--json"] if as_json else [])), names=str(path))


# --- sweep files --------------------------------------------------------------------------


def shrunk_sweep() -> dict[str, Any]:
    """The shrunk ``table1`` sweep, its filter named (the default: the same runs), so that
    mutations reach ``filter_update`` too."""
    return {**builtin_sweep_tables("table1"), **SHRUNK_SWEEP, "filter_update": "standard"}


@pytest.fixture(scope="module")
def full_store(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A store holding every run of the shrunk sweep (so a sweep file that still lists the
    same runs runs nothing), its journal checkpointed: one file."""
    folder = tmp_path_factory.mktemp("store")
    sweep = folder / "small.toml"
    sweep.write_text(tomli_w.dumps(shrunk_sweep()), encoding="utf-8")
    store = folder / "runs.sqlite"
    outcome = run_cli("sweep", sweep, "--db", store, "--workers", "1")
    assert outcome.code == 0, outcome
    assert sorted(p.name for p in folder.iterdir()) == ["runs.sqlite", "small.toml"]
    return store


SCENARIO_FILE = "world.toml"
"""The scenario file next to a sweep file that lists it (in place of ``paper-3``)."""


def sweep_of_a_file() -> dict[str, Any]:
    """The shrunk sweep with its first grid on :data:`SCENARIO_FILE` instead of ``paper-3``."""
    tables = shrunk_sweep()
    tables["grid"][0]["scenarios"] = [SCENARIO_FILE]
    return tables


@fuzz
@given(st.data())
def test_mutated_sweep_files_give_a_result_or_one_line(full_store, data):
    """The sweep file mutated, or the scenario file it lists."""
    if data.draw(st.booleans()):
        file, scenario = data.draw(file_bytes(shrunk_sweep())), None
    else:
        file = tomli_w.dumps(sweep_of_a_file()).encode()
        scenario = data.draw(file_bytes(SCENARIOS["paper-3"]))
    as_json = data.draw(st.booleans())
    with tempfile.TemporaryDirectory() as folder:
        path, store = Path(folder) / "study.toml", Path(folder) / "runs.sqlite"
        path.write_bytes(file)
        if scenario is not None:
            (Path(folder) / SCENARIO_FILE).write_bytes(scenario)
        shutil.copyfile(full_store, store)
        before = snapshot(Path(folder))
        outcome = run_cli("sweep", path, "--db", store, "--workers", "1", *(["--json"] if as_json else []))
        check(outcome, names=str(path))
        if outcome.code == 2:
            assert not changes(before, snapshot(Path(folder))), outcome
        elif as_json:  # how often a fuzzed sweep runs anything (the rest are stored already)
            event("sweep ran runs" if strict_json(outcome.out)["ran"] else "sweep ran none")


# --- results stores -----------------------------------------------------------------------


def columns(db: sqlite3.Connection, table: str) -> list[tuple[str, bool]]:
    """Each column of ``table`` and whether it may be NULL."""
    return [(row[1], not row[3]) for row in db.execute(f"PRAGMA table_info({table})")]


def cell_value(draw: st.DrawFn, current: Any, nullable: bool) -> Any:
    """What a garbled cell holds: its JSON mutated, cut short, another type, or NULL."""
    choices: list[st.SearchStrategy[Any]] = [
        st.text(max_size=12),
        st.binary(max_size=12),
        st.sampled_from([0, -1, 2**63 - 1, 1e300, math.inf, -math.inf, math.nan]),
    ]
    if nullable:
        choices.append(st.none())
    if isinstance(current, str):
        choices.append(st.integers(0, len(current)).map(lambda n: current[:n]))
        try:
            parsed = json.loads(current)
        except json.JSONDecodeError:
            parsed = None
        if isinstance(parsed, dict | list) and parsed:  # mutated inside a table, then taken out
            choices.append(mutated({"_": parsed}).map(lambda d: json.dumps(d.get("_"), default=str)))
    return draw(st.one_of(choices))


@st.composite
def garble_rows(draw: st.DrawFn, path: Path) -> None:
    """Change stored cells, delete or alter tables and rows through SQLite (constraints
    kept: a column NOT NULL never gets NULL)."""
    db = sqlite3.connect(path, isolation_level=None)
    try:
        db.execute("PRAGMA ignore_check_constraints = ON")
        tables = [row[0] for row in db.execute("SELECT name FROM sqlite_master WHERE type = 'table'")]
        tables = [t for t in tables if t != "sqlite_sequence"]
        for _ in range(draw(st.integers(1, 3))):
            table = draw(st.sampled_from(tables))
            kind = draw(st.sampled_from(["cell", "cell", "cell", "drop", "delete", "rename", "column"]))
            if kind == "drop":
                db.execute(f"DROP TABLE {table}")
                tables.remove(table)
            elif kind == "delete":
                db.execute(f"DELETE FROM {table} WHERE rowid IN (SELECT rowid FROM {table} LIMIT 1)")
            elif kind == "rename":
                db.execute(f"ALTER TABLE {table} RENAME TO {table}_old")
                tables.remove(table)
            elif kind == "column":
                name = draw(st.sampled_from([c for c, _ in columns(db, table)]))
                db.execute(f"ALTER TABLE {table} RENAME COLUMN {name} TO {name}_old")
            else:
                rowids = [row[0] for row in db.execute(f"SELECT rowid FROM {table}")]
                if not rowids:
                    continue
                rowid = draw(st.sampled_from(rowids))
                name, nullable = draw(st.sampled_from(columns(db, table)))
                (current,) = db.execute(f"SELECT {name} FROM {table} WHERE rowid = ?", (rowid,)).fetchone()
                value = cell_value(draw, current, nullable)
                with contextlib.suppress(sqlite3.IntegrityError):  # a key made equal to another's
                    db.execute(f"UPDATE {table} SET {name} = ? WHERE rowid = ?", (value, rowid))
            if not tables:
                break
        if draw(st.booleans()):
            db.execute("PRAGMA journal_mode = DELETE")
    finally:
        db.close()


@st.composite
def garble_bytes(draw: st.DrawFn, path: Path) -> None:
    """Flip bytes of the file, cut it short, or add bytes at its end."""
    data = bytearray(path.read_bytes())
    kind = draw(st.sampled_from(["flip", "flip", "truncate", "append"]))
    if kind == "truncate":
        del data[draw(st.integers(0, len(data) - 1)) :]
    elif kind == "append":
        data += draw(st.binary(min_size=1, max_size=64))
    else:
        for _ in range(draw(st.integers(1, 4))):
            position = draw(st.one_of(st.integers(0, 99), st.integers(0, len(data) - 1)))  # header often
            data[position] ^= draw(st.integers(1, 255))
    path.write_bytes(bytes(data))


STORE_COMMANDS = ["report", "sweep"]


@fuzz
@given(st.data())
def test_mutated_stores_give_a_result_or_one_line_and_stay_unchanged_when_refused(full_store, data):
    command = data.draw(st.sampled_from(STORE_COMMANDS))
    as_json = data.draw(st.booleans())
    with tempfile.TemporaryDirectory() as folder:
        store = Path(folder) / "runs.sqlite"
        shutil.copyfile(full_store, store)
        data.draw(st.one_of(garble_rows(store), garble_bytes(store)))
        sweep = Path(folder) / "small.toml"
        sweep.write_text(tomli_w.dumps(shrunk_sweep()), encoding="utf-8")
        before = snapshot(Path(folder))
        argv = ("report", store) if command == "report" else ("sweep", sweep, "--db", store, "--workers", "1")
        outcome = run_cli(*argv, *(["--json"] if as_json else []))
        check(outcome, names=str(store))
        if outcome.code == 2:
            assert not changes(before, snapshot(Path(folder))), outcome


# --- command-line flags -------------------------------------------------------------------

FLAG_EXAMPLES = {"ci": 25, "thorough": 2000}
"""Cases of the flag fuzz by profile (each runs a command of a second at most)."""

flag_fuzz = settings(fuzz, max_examples=FLAG_EXAMPLES.get(hypothesis_profile(), QUICK_EXAMPLES))

COMMAND_LINES = {
    "simulate": ["simulate", "paper-3", "--planner", "circular", "--steps", "2", "--seed", "1"],
    "plan": ["plan", "paper-3", "--planner", "greedy", "--steps-left", "1", "--seed", "1"],
    "nees": ["nees", "paper-3", "--planner", "circular", "--runs", "2", "--steps", "2", "--seed", "1"],
    "animate": [
        "animate", "paper-3", "--planner", "circular", "--steps", "1", "--dpi", "10", "--fps", "2",
        "--every", "1", "--out", "{folder}/run.gif",
    ],
    "table1": ["table1", "--seeds", "2", "--steps", "2", "--in-process", "--run-timeout", "60"],
    "sweep": ["sweep", "{sweep}", "--db", "{store}", "--in-process", "--run-timeout", "60"],
    "report": ["report", "{store}"],
}  # fmt: skip
"""A valid, quick command line of each command, its numeric flags given so that a case
replaces one (``{folder}`` a scratch folder, ``{sweep}`` and ``{store}`` the shrunk sweep
and its full store)."""
EXPENSIVE_AT_THE_TOP = {"--steps", "--runs", "--seeds", "--workers", "--regret-horizon"}
"""Flags whose largest value asks for a long study (a million steps, runs or seeds, a
search of ``U`` to a million steps, thousands of processes): given beyond it, not at it."""
PATH_FLAGS = {"simulate": "--plot", "animate": "--out", "table1": "--out", "report": "--out"}
"""Each command's output path, which a case may replace."""
NOT_NUMBERS = ["", "abc", "nan", "inf", "-inf", "1e400", "0x10", "1.5", "--", "٣"]
"""Flag values that are no number of the flag's kind, or none that is finite."""


def numeric_flags(command: str) -> dict[str, Any]:
    """The numeric flags of ``command``, by flag, with the declaration that bounds each."""
    from activeslam.cli import BoundedFlag, build_parser

    (commands,) = [a for a in build_parser()._actions if a.dest == "command"]
    parser = commands.choices[command]  # type: ignore[index]
    return {a.option_strings[0]: a.type.option for a in parser._actions if isinstance(a.type, BoundedFlag)}


@st.composite
def flag_value(draw: st.DrawFn, flag: str, option: Any) -> str:
    """A value of ``flag``: at or beyond a bound its declaration gives, or no number."""
    whole = option.kind == "integer"
    low = option.minimum if option.minimum is not None else (0 if option.positive else -(10**9))
    edges: list[float] = [low, low - (1 if whole else 1e-9), -1, 0]
    if option.maximum is not None:
        edges += [option.maximum + (1 if whole else option.maximum * 1e-9), 10 * option.maximum]
        if flag not in EXPENSIVE_AT_THE_TOP:
            edges.append(option.maximum)
    edges += [2**63, 10**30] if whole else [1e300, -1e300, 5e-324]
    kind = draw(st.sampled_from(["edge", "edge", "edge", "text"]))
    if kind == "text":
        return draw(st.sampled_from(NOT_NUMBERS))
    value = draw(st.sampled_from(edges))
    return str(int(value)) if whole and float(value).is_integer() else repr(float(value))


def unwritable_path(draw: st.DrawFn, folder: Path, suffix: str) -> str:
    """An output path that cannot be written, or one of the wrong type, or a valid one."""
    (folder / "file").write_text("x")
    (folder / f"folder{suffix}").mkdir()
    return draw(
        st.sampled_from(
            [
                f"{folder}/file/x{suffix}",
                f"{folder}/folder{suffix}",
                f"/proc/x{suffix}",
                f"{folder}/nowhere/x{suffix}",
                f"{folder}/x.xyz",
                f"{folder}/x",
                f"{folder}/x{suffix}",
            ]
        )
    )


@flag_fuzz
@given(st.data())
def test_mutated_flags_give_a_result_or_one_line(full_store, data):
    """One flag of a valid command line replaced: a number at or beyond its bounds, text that
    is no number, or an output path that cannot be written."""
    command = data.draw(st.sampled_from(sorted(COMMAND_LINES)))
    as_json = data.draw(st.booleans())
    with tempfile.TemporaryDirectory() as scratch:
        folder = Path(scratch)
        sweep, store = folder / "small.toml", folder / "runs.sqlite"
        sweep.write_text(tomli_w.dumps(shrunk_sweep()), encoding="utf-8")
        shutil.copyfile(full_store, store)
        argv = [a.format(folder=folder, sweep=sweep, store=store) for a in COMMAND_LINES[command]]
        flags = numeric_flags(command)
        if command in PATH_FLAGS and (not flags or data.draw(st.booleans())):
            flag = PATH_FLAGS[command]
            suffix = ".gif" if command == "animate" else "" if command in ("table1", "report") else ".png"
            value = unwritable_path(data.draw, folder, suffix)
        else:
            flag = data.draw(st.sampled_from(sorted(flags)))
            value = data.draw(flag_value(flag, flags[flag]))
        if flag in argv:
            argv[argv.index(flag) + 1] = value
        else:
            argv += [flag, value]
        event(f"{command} {flag}")
        outcome = run_cli(*argv, *(["--json"] if as_json else []))
        check(outcome, names=value if flag in PATH_FLAGS.values() and outcome.code == 2 else flag)
