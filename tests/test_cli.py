"""The activeslam command: JSON for machines, readable errors for people."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from activeslam.cli import main
from activeslam.lookahead_value import PREDICTORS
from helpers import variant_scenario

KINDS = {"planner", "motion_model", "sensor_model", "objective"}


def run_cli(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def test_plugins_json_lists_the_built_ins(capsys):
    code, out, _ = run_cli(capsys, "plugins", "--json")
    assert code == 0
    entries = json.loads(out)
    assert all(set(e) >= {"kind", "name", "origin", "description"} for e in entries)
    assert all(e["kind"] in KINDS for e in entries)
    names = {e["name"] for e in entries}
    assert {"unicycle", "range_bearing", "circular"} <= names


def test_plugins_table_for_people(capsys):
    code, out, _ = run_cli(capsys, "plugins")
    assert code == 0
    assert out.splitlines()[0].split() == ["kind", "name", "/", "option", "origin", "description"]
    assert "circular" in out
    assert "horizon = 3" in out  # each option with its default and its declared doc
    assert "index (unset)" in out  # an option without a default says so
    assert "Row of U driven at every step" in out
    predictor = next(line for line in out.splitlines() if line.split()[:1] == ["predictor"])
    assert "one of margin, spread, agreement, robot_share, bearing_ratio, edge" in predictor
    assert "``" not in out
    assert ":data:" not in out


def test_plugins_json_lists_options_with_defaults(capsys):
    code, out, _ = run_cli(capsys, "plugins", "--json")
    assert code == 0
    entries = {(e["kind"], e["name"]): e for e in json.loads(out)}
    hybrid = {o["name"]: o for o in entries[("planner", "hybrid")]["options"]}
    assert hybrid["horizon"] == {
        "name": "horizon",
        "required": False,
        "default": 3,
        "type": "integer",
        "minimum": 1,
        "description": "N0, the steps searched while more than N0 are left.",
    }
    adaptive = {o["name"]: o for o in entries[("planner", "adaptive")]["options"]}
    assert adaptive["predictor"]["choices"] == list(PREDICTORS)
    waypoints = {o["name"]: o for o in entries[("planner", "waypoints")]["options"]}
    assert not waypoints["waypoints"]["required"]  # unset: the scenario's [route]
    assert waypoints["waypoints"]["default"] is None
    assert waypoints["reach"] == {
        "name": "reach",
        "required": False,
        "default": None,
        "type": "number",
        "maximum": 1e6,
        "positive": True,
        "nullable": True,
        "description": waypoints["reach"]["description"],
    }
    assert hybrid["objective"]["default"] == "trace"
    unicycle = {o["name"]: o for o in entries[("motion_model", "unicycle")]["options"]}
    assert unicycle["noise_std"]["default"] == [0.1, 0.05]
    assert entries[("objective", "trace")]["options"] == []


def test_version_names_the_kernels_in_use(capsys):
    from activeslam import __version__
    from activeslam._compiled import compiled_module_name
    from activeslam.lookahead import compiled_kernels

    with pytest.raises(SystemExit) as stopped:
        main(["--version"])
    assert stopped.value.code == 0
    version, kernels = capsys.readouterr().out.splitlines()
    assert version == f"activeslam {__version__}"
    loaded = compiled_kernels().__name__.rpartition(".")[2]
    if loaded.startswith(compiled_module_name(b"")[:20]):  # the build: named, by its file
        assert kernels.startswith(f"kernels: ahead-of-time build {loaded}.")
    else:
        assert kernels.startswith("kernels: numba's just-in-time compilation (")


def test_simulate_json_has_the_documented_fields(capsys):
    code, out, _ = run_cli(
        capsys, "simulate", "paper-7", "--planner", "circular", "--steps", "50", "--seed", "1", "--json"
    )
    assert code == 0
    record = json.loads(out)
    assert {
        "controls",
        "trace",
        "final_trace",
        "final_trace_per_state",
        "states",
        "true_poses",
        "est_poses",
    } <= set(record)
    assert len(record["trace"]) == 51
    assert len(record["controls"]) == 50
    assert record["states"] == 3 + 2 * 7
    assert len(record["true_poses"]) == len(record["est_poses"]) == 51


@pytest.mark.process
def test_the_same_command_twice_prints_the_same_result():
    command = [
        sys.executable,
        "-m",
        "activeslam",
        "simulate",
        "paper-7",
        "--planner",
        "circular",
        "--steps",
        "50",
        "--seed",
        "1",
        "--json",
    ]
    env = {**os.environ, "ACTIVESLAM_DISABLE_PLUGIN_AUTOLOAD": "1"}
    outputs = [subprocess.run(command, capture_output=True, text=True, check=True, env=env) for _ in range(2)]
    first, second = (json.loads(o.stdout) for o in outputs)
    first.pop("planning_seconds")
    second.pop("planning_seconds")
    assert first == second
    assert outputs[0].stderr == ""


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["simulate", "nowhere.toml", "--planner", "circular"], "no such file"),
        (["simulate", "paper-3", "--planner", "zigzag"], "unknown planner 'zigzag'"),
        (["simulate", "paper-3", "--planner", "circular", "-o", "index"], "key=value"),
        (["simulate", "paper-3", "--planner", "circular", "-o", "size=2"], "'size'"),
        *[  # the names of Registry.create's own arguments are options like any other
            (["simulate", "paper-3", "--planner", "circular", "-o", f"{name}=1"], f"argument {name!r}; it")
            for name in ("name", "kind", "spec")
        ],
        (
            ["simulate", "paper-3", "--planner", "circular", "--steps", "0"],
            "argument --steps: must be at least 1",
        ),
    ],
)
def test_bad_input_is_one_clear_line_and_exit_2(capsys, argv, message):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2
    assert out == ""
    assert message in err
    assert "Traceback" not in err
    assert len(err.strip().splitlines()) == 1


def test_a_step_that_breaks_the_covariance_stops_the_run_with_one_line_naming_it(capsys, tmp_path):
    """Sensor noise of 1e6 makes the update's covariance indefinite: refused, not printed."""
    scenario = variant_scenario(tmp_path / "loud.toml", "paper-3", sensor={"noise_std": [1e6, 1e6]})
    code, out, err = run_cli(capsys, "simulate", str(scenario), "--planner", "circular")
    assert code == 2
    assert out == ""
    assert err.startswith("activeslam simulate: error: step 2: update with landmarks [0, 1, 2]")
    assert "not positive semi-definite" in err
    assert len(err.strip().splitlines()) == 1


@pytest.mark.parametrize("name", ["a\nb", "a\rb", "a\x85b", "a\u2028b"])
def test_a_line_break_in_a_name_from_the_file_stays_on_the_error_line(capsys, tmp_path, name):
    """A quoted TOML key may hold a line break; the error names it escaped, on one line."""
    path = tmp_path / "world.toml"
    path.write_text(f"{json.dumps(name)} = 1\n", encoding="utf-8")
    code, out, err = run_cli(capsys, "simulate", str(path), "--planner", "greedy")
    assert (code, out) == (2, "")
    assert err.splitlines() == [
        f"activeslam simulate: error: {path}: unknown table [{repr(name)[1:-1]}]; "
        "expected: motion, sensor, robot, landmarks, controls, run, belief, world, filter, route, association"
    ]
