"""Table I: the command, its JSON and figures, and the statistics behind it."""

from __future__ import annotations

import ast
import importlib.util
import json
import re
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from activeslam import ActiveSlamError, ConfigurationError, executors
from activeslam.cli import main
from activeslam.experiments import mean_ci, paired, table1

ROW_FIELDS = {"sim", "planner", "steps", "landmarks", "controls", "mean", "ci95", "seeds"}


@pytest.mark.process
def test_table1_command_writes_table_figures_and_json(capsys, tmp_path):
    out = tmp_path / "results"
    assert main(["table1", "--seeds", "2", "--steps", "10", "--out", str(out), "--json"]) == 0
    result = json.loads(capsys.readouterr().out)
    rows = result["rows"]
    assert len(rows) == 6
    assert all(set(row) >= ROW_FIELDS for row in rows)
    assert {(r["sim"], r["landmarks"]) for r in rows} == {(s, m) for s in (0, 1, 2) for m in (3, 7)}
    assert {r["planner"] for r in rows} == {"circular", "greedy", "hybrid"}
    for row in rows:
        low, high = row["ci95"]
        assert low <= row["mean"] <= high
        assert row["seeds"] == 2
        assert row["controls"] == (None if row["sim"] == 0 else row["landmarks"])
    comparisons = {(p["scenario"], p["comparison"]) for p in result["paired"]}
    assert ("paper-7", "mpc vs greedy") in comparisons
    for name in ("fig1.png", "trace.png"):
        assert (out / name).read_bytes()[:4] == b"\x89PNG"
    assert "Sim" in (out / "table1.txt").read_text()
    assert json.loads((out / "table1.json").read_text())["rows"] == rows


def test_every_planner_meets_the_same_seeds():
    table = table1(seeds=2, steps=[5], in_process=True)
    seeds = {}
    for summary in table.summaries:
        seeds.setdefault((summary.spec.scenario, summary.spec.planner), set()).add(summary.spec.seed)
    assert set(map(frozenset, seeds.values())) == {frozenset({0, 1})}


def test_mean_ci_is_the_student_t_interval():
    values = [1.0, 2.0, 4.0, 7.0]
    mean, low, high = mean_ci(values)
    expected = stats.t.interval(0.95, 3, loc=np.mean(values), scale=stats.sem(values))
    assert mean == pytest.approx(3.5)
    assert (low, high) == pytest.approx(expected)


def test_paired_statistics():
    result = paired("a vs b", [1.0, 2.0, 3.0], [2.0, 2.5, 2.0])
    assert result["win_rate"] == pytest.approx(2 / 3)
    assert result["mean_difference"] == pytest.approx((-1.0 - 0.5 + 1.0) / 3)


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["table1", "--seeds", "1"], "seeds must be an integer of at least 2"),
        (["table1", "--steps", "50,abc"], "--steps must be a comma-separated list"),
        (["table1", "--steps", "0"], "steps must be positive"),
    ],
)
def test_bad_table1_arguments(capsys, argv, message):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def test_table1_rejects_bad_seeds_in_the_api():
    with pytest.raises(ConfigurationError):
        table1(seeds=True)


def test_table1_is_a_built_in_sweep_kept_in_a_store_and_reported(capsys, tmp_path):
    db = tmp_path / "table1.sqlite"
    argv = ["table1", "--seeds", "2", "--steps", "5", "--in-process", "--db", str(db), "--json"]
    assert main(argv) == 0
    first = json.loads(capsys.readouterr().out)
    assert main(argv) == 0  # everything is stored: nothing runs again
    second = json.loads(capsys.readouterr().out)
    assert second["rows"] == first["rows"]
    assert main(["report", str(db), "--json"]) == 0
    report = json.loads(capsys.readouterr().out)
    assert (report["metric"], report["runs"]) == ("trace_per_state", 12)
    means = {(r["scenario"], r["configured"].split("(")[0]): r["mean"] for r in report["rows"]}
    assert {(r["scenario"], r["planner"]): r["mean"] for r in first["rows"]} == pytest.approx(means)
    labels = {r["configured"]: r["planner"] for r in report["rows"]}  # the sweep file's labels
    assert labels == {
        "circular(index=2)": "circular",
        "circular(index=4)": "circular",
        "greedy": "greedy",
        "hybrid(horizon=3)": "mpc",
    }
    assert {p["baseline"] for p in report["paired"]} == {"circular"}


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["table1", "--workers", "0"], "argument --workers: must be at least 1"),
        (["table1", "--dask", "tcp://127.0.0.1:9", "--workers", "2"], "an existing Dask cluster has its own"),
    ],
)
def test_bad_executor_arguments(capsys, argv, message):
    assert main(argv) == 2
    assert message in capsys.readouterr().err


def flags_named(message: str) -> list[str]:
    """The command-line flags (``--name``) a message names."""
    return re.findall(r"(?<![\w-])--[a-z][a-z-]*", message)


def test_the_executors_errors_name_no_command_line_flag():
    """Library errors are in the library's terms: no string an executors module raises names a flag."""
    package = Path(executors.__file__).parent
    for path in sorted(package.glob("*.py")):
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Raise):
                texts = [
                    c.value
                    for c in ast.walk(node)
                    if isinstance(c, ast.Constant) and isinstance(c.value, str)
                ]
                assert not flags_named(" ".join(texts)), f"{path.name}:{node.lineno} names a flag"


def test_a_dask_error_names_the_parameter_and_the_command_line_adds_its_flags(capsys):
    from activeslam.executors import dask_executor

    with pytest.raises(ConfigurationError, match="an existing Dask cluster has its own workers") as caught:
        dask_executor("tcp://127.0.0.1:9", workers=2).__enter__()
    assert "workers" in str(caught.value)
    assert not flags_named(str(caught.value))
    assert main(["table1", "--dask", "tcp://127.0.0.1:9", "--workers", "2"]) == 2
    error = capsys.readouterr().err
    assert "--dask tcp://127.0.0.1:9 --workers 2: " in error
    assert str(caught.value) in error


def test_a_missing_tls_package_is_named_with_the_flags_given(capsys, monkeypatch):
    """``--dask local`` without ``cryptography``: one line naming the flags and the package,
    before any cluster starts."""
    find_spec = importlib.util.find_spec
    monkeypatch.setattr(
        importlib.util, "find_spec", lambda name, *a: None if name == "cryptography" else find_spec(name, *a)
    )
    assert main(["table1", "--seeds", "2", "--steps", "3", "--dask", "local", "--workers", "1"]) == 2
    error = capsys.readouterr().err
    assert "--dask local --workers 1: a local Dask cluster needs the 'cryptography' package" in error
    assert len(error.strip().splitlines()) == 1


def test_an_unreachable_dask_scheduler_is_a_clear_error():
    from activeslam.errors import ExecutorError
    from activeslam.executors import dask_executor

    unreachable = dask_executor("tcp://127.0.0.1:9", timeout=1)
    with pytest.raises(ExecutorError, match=r"cannot reach the Dask scheduler at 'tcp://127.0.0.1:9'"):
        unreachable.__enter__()


def test_failed_runs_are_one_clear_error_naming_the_first():
    from activeslam.executors import summaries_or_error
    from activeslam.runs import RunFailure, RunSpec

    spec = RunSpec("paper-3", "greedy", (), 5, 7)
    with pytest.raises(
        ActiveSlamError, match=r"1 of 1 runs of Table I failed; first: greedy on paper-3, seed 7: boom"
    ):
        summaries_or_error([RunFailure(spec, "boom")], "Table I")
    assert summaries_or_error([], "Table I") == []
