"""``--json`` is strict JSON, and under ``--json`` an error is one JSON object on stderr."""

from __future__ import annotations

import json

import numpy as np
import pytest

from activeslam.cli import main
from helpers import variant_scenario


def _refuse(constant: str) -> None:
    raise AssertionError(f"not strict JSON: {constant}")


def strict_loads(text: str) -> object:
    """``json.loads`` that fails on NaN, Infinity and -Infinity."""
    return json.loads(text, parse_constant=_refuse)


def test_plan_logdet_of_a_singular_covariance_is_null(capsys, tmp_path):
    # A certain start pose and no process noise: the covariance is singular.
    scenario = variant_scenario(
        tmp_path / "singular.toml", "paper-3", motion={"noise_std": [0.0, 0.0]}, robot={"pose_std": [0.0] * 3}
    )
    argv = ["plan", str(scenario), "--planner", "greedy", "--objective", "logdet", "--json"]
    assert main(argv) == 0
    record = strict_loads(capsys.readouterr().out)
    assert isinstance(record, dict)
    assert record["objective"] is None
    assert record["sequence_indices"] == [0]


def test_json_writes_every_non_finite_number_as_null():
    from activeslam.cli import _json

    value = {
        "list": [float("nan"), (np.inf, 1.5)],
        "array": np.array([[1.0, -np.inf]]),
        "scalars": [np.float32("nan"), np.float64(2.0), np.int64(3), np.bool_(True)],
        "plain": [None, "text", 4, False],
    }
    assert strict_loads(_json(value)) == {
        "list": [None, [None, 1.5]],
        "array": [[1.0, None]],
        "scalars": [None, 2.0, 3, True],
        "plain": [None, "text", 4, False],
    }


ERRORS = [
    pytest.param(["plan", "nosuch", "--planner", "greedy"], "no built-in scenario", id="bad-scenario"),
    pytest.param(["plan", "paper-3", "--planner", "greedy", "-o", "nosuch=1"], "'nosuch'", id="bad-option"),
    pytest.param(["simulate", "paper-3", "--planner", "mpc"], "max_nodes", id="refused-search"),
    pytest.param(["report", "nosuch.sqlite"], "no such results store", id="no-store"),
]


@pytest.mark.parametrize(("argv", "says"), ERRORS)
def test_an_error_under_json_is_one_json_object_on_stderr(capsys, tmp_path, monkeypatch, argv, says):
    monkeypatch.chdir(tmp_path)
    assert main([*argv, "--json"]) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert len(captured.err.splitlines()) == 1
    error = strict_loads(captured.err)
    assert isinstance(error, dict)
    assert error.keys() == {"error", "command", "exit_code"}
    assert error["command"] == argv[0]
    assert error["exit_code"] == 2
    assert says in error["error"]


@pytest.mark.parametrize(("argv", "says"), ERRORS)
def test_an_error_without_json_stays_one_line_of_text(capsys, tmp_path, monkeypatch, argv, says):
    monkeypatch.chdir(tmp_path)
    assert main(argv) == 2
    captured = capsys.readouterr()
    assert captured.out == ""
    assert len(captured.err.splitlines()) == 1
    assert captured.err.startswith(f"activeslam {argv[0]}: error: ")
    assert says in captured.err


def interrupted(*args: object, **kwargs: object) -> None:
    """Stands in for the work of a command: the user presses Ctrl-C."""
    raise KeyboardInterrupt


@pytest.mark.parametrize("as_json", [False, True])
@pytest.mark.parametrize(
    ("patched", "argv", "says"),
    [
        # a study says what it kept
        ("activeslam.executors.run_sweep", ["sweep", "table1", "--db", "{db}", "--in-process"], ""),
        (
            "activeslam.cli._simulated",
            ["simulate", "paper-3", "--planner", "greedy"],
            "the command did not finish",
        ),
    ],
)
def test_ctrl_c_ends_with_130_and_one_line_and_under_json_one_object(
    capsys, tmp_path, monkeypatch, as_json, patched, argv, says
):
    """Ctrl-C during a study (``sweep``) or any other command (``simulate``) ends with 130
    and one line: text, or one JSON object."""
    monkeypatch.setattr(patched, interrupted)
    db = str(tmp_path / "results.sqlite")
    argv = [arg.replace("{db}", db) for arg in argv] + (["--json"] if as_json else [])
    assert main(argv) == 130
    captured = capsys.readouterr()
    assert captured.out == ""
    lines = captured.err.splitlines()
    assert len(lines) == 1
    message = f"interrupted (SIGINT); {says}"
    if as_json:
        record = strict_loads(lines[0])
        assert record == {"error": record["error"], "command": argv[0], "exit_code": 130}
        assert record["error"].startswith(message)
    else:
        assert lines[0].startswith(f"activeslam {argv[0]}: {message}")
