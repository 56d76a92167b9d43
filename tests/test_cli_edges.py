"""The command line at its edges: every numeric flag bounded as the file field it stands
for, outputs checked before the work, one line (one JSON line under ``--json``) for every
error argparse finds, warnings included, a sweep with failed runs exits non-zero, and the
kernels' fallback said."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import warnings
from pathlib import Path

import pytest

from activeslam import _compiled
from activeslam.cli import RUNS_FAILED, build_parser, main
from activeslam.errors import ActiveSlamWarning
from activeslam.lookahead import compiled_kernels
from activeslam.scenario import MAX_STEPS
from activeslam.sweepfile import MAX_RUN_TIMEOUT, MAX_SEED
from helpers import variant_scenario


def run(capsys, *argv):
    code = main([str(a) for a in argv])
    captured = capsys.readouterr()
    return code, captured.out, captured.err


def one_json_line(err: str) -> dict:
    lines = err.splitlines()
    assert len(lines) == 1, err
    return json.loads(lines[0])


def never_runs(monkeypatch):
    """Fail the test if a run starts: the refusal must come first."""
    monkeypatch.setattr("activeslam.cli.simulate", lambda *a, **k: pytest.fail("ran before refusing"))


# --- item 1: limits the files enforce, the flags too --------------------------------------

BEYOND = [
    (["simulate", "paper-3", "--planner", "circular", "--steps", str(MAX_STEPS + 1)], "--steps"),
    (["animate", "paper-3", "--planner", "circular", "--steps", str(10**12), "--out", "x.gif"], "--steps"),
    (["nees", "paper-3", "--planner", "circular", "--steps", str(10**12)], "--steps"),
    (["nees", "paper-3", "--planner", "circular", "--runs", str(10**12)], "--runs"),
    (["plan", "paper-3", "--planner", "greedy", "--steps-left", str(10**11)], "--steps-left"),
    (["plan", "paper-3", "--planner", "greedy", "--horizon", "0"], "--horizon"),
    (["simulate", "paper-3", "--planner", "circular", "--regret-horizon", str(10**7)], "--regret-horizon"),
    (["simulate", "paper-3", "--planner", "circular", "--seed", str(MAX_SEED + 1)], "--seed"),
    (["sweep", "table1", "--db", "x.sqlite", "--run-timeout", "3000000"], "--run-timeout"),
    (["sweep", "table1", "--db", "x.sqlite", "--run-timeout", "nan"], "--run-timeout"),
    (["sweep", "table1", "--db", "x.sqlite", "--workers", "0"], "--workers"),
    (["table1", "--run-timeout", "1e300"], "--run-timeout"),
    (["table1", "--seeds", str(10**12)], "--seeds"),
    (["animate", "paper-3", "--planner", "circular", "--dpi", "0.001", "--out", "x.gif"], "--dpi"),
    (["animate", "paper-3", "--planner", "circular", "--dpi", "100000", "--out", "x.gif"], "--dpi"),
    (["animate", "paper-3", "--planner", "circular", "--fps", "nan", "--out", "x.gif"], "--fps"),
    (["animate", "paper-3", "--planner", "circular", "--every", "0", "--out", "x.gif"], "--every"),
]


@pytest.mark.parametrize("as_json", [False, True])
@pytest.mark.parametrize(("argv", "flag"), BEYOND)
def test_a_number_beyond_its_flags_bound_is_one_line_before_any_work(
    capsys, tmp_path, monkeypatch, argv, flag, as_json
):
    monkeypatch.chdir(tmp_path)
    never_runs(monkeypatch)
    monkeypatch.setattr("activeslam.executors.run_sweep", lambda *a, **k: pytest.fail("swept"))
    code, out, err = run(capsys, *argv, *(["--json"] if as_json else []))
    assert (code, out) == (2, "")
    if as_json:
        error = one_json_line(err)
        assert error == {"error": error["error"], "command": argv[0], "exit_code": 2}
        message = error["error"]
    else:
        (message,) = err.splitlines()
        assert message.startswith(f"activeslam {argv[0]}: error: argument {flag}: ")
    assert f"argument {flag}: " in message
    assert not list(tmp_path.iterdir())  # no store, no figure


def test_the_flags_and_the_files_share_one_bound(capsys, tmp_path):
    """--steps and [run] steps take the same largest value, and refuse the next alike."""
    for steps, fine in ((MAX_STEPS, True), (MAX_STEPS + 1, False)):
        scenario = variant_scenario(tmp_path / f"s{steps}.toml", "paper-3", run={"steps": steps})
        code, _, err = run(capsys, "plan", scenario, "--planner", "greedy")
        assert (code == 0) == fine, err
        code, _, err = run(capsys, "plan", "paper-3", "--planner", "greedy", "--steps-left", steps)
        assert (code == 0) == fine, err
    assert MAX_RUN_TIMEOUT * 1000 < 2**31  # the pool's wait holds milliseconds in 32 bits


def test_every_numeric_flag_is_bounded(capsys):
    """Each flag that takes a number reads it through a declaration (its help says the bounds)."""
    parser = build_parser()
    commands = parser._subparsers._group_actions[0].choices  # type: ignore[union-attr]
    unbounded = [
        (name, action.dest)
        for name, command in commands.items()
        for action in command._actions
        if action.type in (int, float)
    ]
    assert unbounded == []


def test_waypoints_beyond_the_coordinate_bound_are_one_line(capsys):
    code, _, err = run(
        capsys, "simulate", "paper-3", "--planner", "waypoints", "-o", "waypoints=[[1e300, 0]]"
    )
    assert code == 2
    assert "waypoints must lie within ±1e+06" in err
    assert len(err.splitlines()) == 1


# --- item 2: outputs checked before the work ----------------------------------------------


def unwritable_targets(tmp_path: Path) -> dict[str, Path]:
    (tmp_path / "file").write_text("x")
    (tmp_path / "x.gif").mkdir()
    (tmp_path / "x.png").mkdir()
    return {
        "parent is a file": tmp_path / "file" / "x.gif",
        "a folder of that name": tmp_path / "x.gif",
        "/proc": Path("/proc/x.gif"),
        "no such folder": tmp_path / "nowhere" / "x.gif",
    }


@pytest.mark.parametrize("case", ["parent is a file", "a folder of that name", "/proc", "no such folder"])
def test_animate_out_is_checked_before_the_run(capsys, tmp_path, monkeypatch, case):
    if case == "/proc" and not Path("/proc").is_dir():
        pytest.skip("no /proc")
    never_runs(monkeypatch)
    target = unwritable_targets(tmp_path)[case]
    code, out, err = run(capsys, "animate", "paper-3", "--planner", "circular", "--out", target)
    assert (code, out) == (2, "")
    (line,) = err.splitlines()
    assert line.startswith(f"activeslam animate: error: --out {target}: ")


@pytest.mark.parametrize("case", ["parent is a file", "a folder of that name", "/proc", "no such folder"])
def test_simulate_plot_is_checked_before_the_run(capsys, tmp_path, monkeypatch, case):
    if case == "/proc" and not Path("/proc").is_dir():
        pytest.skip("no /proc")
    never_runs(monkeypatch)
    target = unwritable_targets(tmp_path)[case].with_suffix(".png")
    code, out, err = run(capsys, "simulate", "paper-3", "--planner", "circular", "--plot", target)
    assert (code, out) == (2, "")
    (line,) = err.splitlines()
    assert line.startswith(f"activeslam simulate: error: --plot {target}: ")
    if case == "no such folder":
        assert "does not exist" in line
        assert not target.parent.exists()  # not made


@pytest.mark.parametrize("name", ["x.xyz", "figure"])
def test_simulate_plot_of_a_type_matplotlib_does_not_write_is_refused_before_the_run(
    capsys, tmp_path, monkeypatch, name
):
    never_runs(monkeypatch)
    code, _, err = run(capsys, "simulate", "paper-3", "--planner", "circular", "--plot", tmp_path / name)
    assert code == 2
    (line,) = err.splitlines()
    assert "a figure's type is its suffix, one of " in line
    assert ".png" in line


def test_table1_out_that_cannot_be_written_is_refused_before_the_work_and_prints_nothing(capsys, monkeypatch):
    if not Path("/proc").is_dir():
        pytest.skip("no /proc")
    monkeypatch.setattr("activeslam.experiments.table1", lambda *a, **k: pytest.fail("ran"))
    code, out, err = run(capsys, "table1", "--out", "/proc/t1", "--json")
    assert (code, out) == (2, "")
    assert one_json_line(err)["error"].startswith("--out /proc/t1: cannot write in /proc")


def test_report_out_in_a_file_is_refused_before_reading(capsys, tmp_path):
    (tmp_path / "file").write_text("x")
    code, _, err = run(capsys, "report", tmp_path / "none.sqlite", "--out", tmp_path / "file" / "r")
    assert code == 2
    assert "is a file, not a folder" in err


def test_a_disk_that_fills_while_animate_writes_is_one_line(capsys, tmp_path, monkeypatch):
    def full(*args: object, **kwargs: object) -> int:
        raise OSError(28, "No space left on device")

    monkeypatch.setattr("activeslam.plot.animate", full)
    target = tmp_path / "run.gif"
    code, out, err = run(
        capsys, "animate", "paper-3", "--planner", "circular", "--steps", "1", "--out", target
    )
    assert (code, out) == (2, "")
    assert err.splitlines() == [
        f"activeslam animate: error: --out {target}: cannot be written: [Errno 28] No space left on device"
    ]


# --- item 3: a sweep whose runs fail ------------------------------------------------------


def test_a_sweep_with_failed_runs_exits_non_zero_with_one_line(capsys, tmp_path, monkeypatch):
    sweep = tmp_path / "study.toml"
    sweep.write_text('scenarios = ["paper-3"]\nseeds = 2\nsteps = 2\nplanners = ["greedy"]\n')

    def failing(*args: object, **kwargs: object) -> None:
        raise RuntimeError("no")

    monkeypatch.setattr("activeslam.runs.simulate", failing)
    db = tmp_path / "runs.sqlite"
    code, out, err = run(capsys, "sweep", sweep, "--db", db, "--in-process")
    assert code == RUNS_FAILED, err
    assert "2 ran (2 failed)" in out
    (line,) = err.splitlines()
    assert line.startswith("activeslam sweep: 2 of the sweep's 2 runs are stored as failed")
    code, out, err = run(capsys, "sweep", sweep, "--db", db, "--in-process", "--json")  # runs nothing
    assert code == RUNS_FAILED
    assert json.loads(out)["failed_in_store"] == 2
    assert one_json_line(err)["exit_code"] == RUNS_FAILED


@pytest.mark.parametrize(
    ("planner", "scenario", "says"),
    [
        ('{ name = "hybrid", options = { horizon = 30 } }', "paper-3", "over the limit max_nodes"),
        ('{ name = "mpc" }', "paper-3", "over the limit max_nodes"),
        ('{ name = "explore", options = { spacing = 0.001 } }', "world-35", "grid points"),
    ],
)
def test_a_combination_that_can_only_fail_is_refused_before_the_first_run(
    capsys, tmp_path, planner, scenario, says
):
    sweep = tmp_path / "study.toml"
    sweep.write_text(f'scenarios = ["{scenario}"]\nseeds = 3\nplanners = [{planner}]\n')
    db = tmp_path / "runs.sqlite"
    code, _, err = run(capsys, "sweep", sweep, "--db", db)
    assert code == 2
    (line,) = err.splitlines()
    assert line.startswith(f"activeslam sweep: error: {sweep}: planners[0]: with scenario '{scenario}'")
    assert "every run fails" in line
    assert says in line
    assert not db.exists()


def test_an_unset_spacing_too_fine_for_the_world_says_where_it_came_from(capsys, tmp_path):
    scenario = variant_scenario(tmp_path / "near.toml", "world-35", sensor={"max_range": 1e-3})
    code, _, err = run(capsys, "simulate", scenario, "--planner", "explore", "--steps", "2")
    assert code == 2
    assert "the option spacing is unset: half the sensor's max_range, 0.0005 m" in err


def test_a_fine_grid_warns_in_one_line(capsys):
    argv = ["plan", "world-35", "--planner", "explore", "-o", "spacing=0.12", "--steps-left", "1"]
    code, _, err = run(capsys, *argv)
    assert code == 0
    (line,) = err.splitlines()
    assert line.startswith("activeslam plan: warning: spacing 0.12 m lays 697,225 grid points")
    code, _, err = run(capsys, *argv, "--json")
    assert code == 0
    record = one_json_line(err)
    assert record["command"] == "plan"
    assert record["warnings"][0].startswith("spacing 0.12 m lays")


# --- item 4: --json is JSON ---------------------------------------------------------------

USAGE_ERRORS = [
    ["simulate", "paper-3", "--planner", "circular", "--steps", "abc"],
    ["simulate", "paper-3"],  # no --planner
    ["animate", "paper-3", "--planner", "circular", "--fps", "nan", "--out", "x.gif"],
    ["plugins", "--bogus"],
    ["nosuchcommand"],
    [],
]


@pytest.mark.parametrize("argv", USAGE_ERRORS)
def test_a_usage_error_is_one_line_and_under_json_one_json_object(capsys, argv):
    code, out, err = run(capsys, *argv, "--json")
    assert (code, out) == (2, "")
    error = one_json_line(err)
    assert error["exit_code"] == 2
    assert "--help)" in error["error"]
    code, out, err = run(capsys, *argv)
    assert (code, out) == (2, "")
    (line,) = err.splitlines()
    assert line.startswith("activeslam")
    assert ": error: " in line


def test_numpy_warnings_under_json_join_the_one_json_line(capsys, monkeypatch):
    """A warning during a failing command is kept in its one JSON line, not printed beside it."""

    def warns_then_fails(*args: object, **kwargs: object) -> None:
        warnings.warn("overflow encountered in multiply", RuntimeWarning, stacklevel=1)
        from activeslam.errors import ConfigurationError

        raise ConfigurationError("bad")

    monkeypatch.setattr("activeslam.cli.simulate", warns_then_fails)
    with warnings.catch_warnings():
        warnings.simplefilter("default")  # the suite makes warnings errors; a user's shell does not
        code, out, err = run(capsys, "simulate", "paper-3", "--planner", "circular", "--json")
    assert (code, out) == (2, "")
    assert one_json_line(err) == {
        "error": "bad",
        "command": "simulate",
        "exit_code": 2,
        "warnings": ["RuntimeWarning: overflow encountered in multiply"],
    }


def test_the_deprecated_horizon_under_json_is_a_warning_in_json(capsys):
    code, out, err = run(capsys, "plan", "paper-3", "--planner", "greedy", "--horizon", "2", "--json")
    assert code == 0
    json.loads(out)
    assert "--horizon is deprecated" in one_json_line(err)["warnings"][0]


# --- item 7: the compiled kernels ---------------------------------------------------------


def installed_build() -> Path:
    name = _compiled.compiled_module_name(_compiled.KERNEL_SOURCE.read_bytes())
    found = [p for p in _compiled.PACKAGE_FOLDER.glob(f"{name}.*") if p.suffix in (".so", ".pyd")]
    if not found:
        pytest.skip("no ahead-of-time build installed")
    return found[0]


def test_a_truncated_build_is_found_damaged_without_loading_it(tmp_path):
    build = installed_build()
    data = build.read_bytes()
    assert _compiled.truncation(build) is None
    for keep in (10, len(data) // 2, len(data) - 1):
        cut = tmp_path / build.name
        cut.write_bytes(data[:keep])
        assert _compiled.truncation(cut) is not None
        assert _compiled.ahead_of_time_kernels(tmp_path) is None
        assert _compiled.why_just_in_time(tmp_path).startswith(f"the build {build.name} is damaged (")
        assert _compiled.kernels_in_use(tmp_path).startswith("numba's just-in-time compilation (the build")


@pytest.mark.process
def test_loading_a_truncated_copy_falls_back_instead_of_ending_the_process(tmp_path):
    """What the process does with a cut copy: no SIGBUS, the fallback (in a fresh process)."""
    build = installed_build()
    (tmp_path / build.name).write_bytes(build.read_bytes()[: build.stat().st_size // 2])
    code = (
        "import sys; from pathlib import Path; from activeslam._compiled import ahead_of_time_kernels; "
        f"print(ahead_of_time_kernels(Path({str(tmp_path)!r})))"
    )
    env = {**os.environ, "ACTIVESLAM_DISABLE_PLUGIN_AUTOLOAD": "1"}
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, timeout=120)
    assert (done.returncode, done.stdout, done.stderr) == (0, "None\n", "")


def test_why_just_in_time_names_a_missing_or_stale_build(tmp_path):
    assert "no build is installed" in _compiled.why_just_in_time(tmp_path)
    shutil.copyfile(installed_build(), tmp_path / f"{_compiled.MODULE_PREFIX}0123456789abcdef.so")
    assert "is of another version of _kernels.py" in _compiled.why_just_in_time(tmp_path)


def test_the_fallback_says_once_why_it_is_slower(capsys, monkeypatch):
    monkeypatch.setattr("activeslam.lookahead._AHEAD_OF_TIME_KERNELS", None)
    monkeypatch.setattr("activeslam._compiled.why_just_in_time", lambda folder=None: "no build is installed")
    _compiled.just_in_time_kernels.cache_clear()
    compiled_kernels.cache_clear()
    try:
        argv = ["plan", "paper-3", "--planner", "hybrid", "--steps-left", "2"]
        code, _, err = run(capsys, *argv)
        assert code == 0
        assert err.splitlines() == [
            "activeslam plan: warning: the look-ahead kernels are compiled just in time: no build is "
            "installed; the first search of each process takes seconds longer (reinstall activeslam "
            "to build them)"
        ]
        code, _, err = run(capsys, *argv)
        assert (code, err) == (0, "")  # once a process
        _compiled.just_in_time_kernels.cache_clear()
        with pytest.warns(ActiveSlamWarning, match="compiled just in time"):
            _compiled.just_in_time_kernels()
    finally:
        _compiled.just_in_time_kernels.cache_clear()
        compiled_kernels.cache_clear()


# --- item 9: the smaller ones -------------------------------------------------------------


@pytest.mark.parametrize("planner", ["greedy", "explore", "lawnmower"])
def test_a_world_without_landmarks_runs(capsys, tmp_path, planner):
    scenario = tmp_path / "empty.toml"
    text = (Path(__file__).parent / "test_scenario.py").read_text(encoding="utf-8")
    scenario.write_text(text.split('MINIMAL = """')[1].split('"""')[0].replace("[[5.0, 5.0]]", "[]"))
    code, out, err = run(capsys, "simulate", scenario, "--planner", planner, "--steps", "3")
    assert (code, err) == (0, "")
    assert "mapped              0 of 0 landmarks" in out


def test_plan_says_what_a_decisions_details_mean(capsys):
    code, out, _ = run(capsys, "plan", "world-35", "--planner", "explore", "--steps-left", "2")
    assert code == 0
    frontier = next(line for line in out.splitlines() if line.startswith("frontier "))
    assert frontier.split()[1] in ("yes", "no")
    assert "(whether it headed for the nearest unseen point" in frontier


def test_every_option_help_is_whole_plain_text(capsys):
    """``plugins`` shows each option's doc whole: sentences, no reST markup, the choices
    of a choice named."""
    code, out, _ = run(capsys, "plugins", "--json")
    assert code == 0
    for entry in json.loads(out):
        for option in entry["options"]:
            doc = option["description"]
            if option["type"] == "any":
                continue
            assert doc.endswith("."), (entry["name"], option["name"], doc)
            assert "``" not in doc
            assert ":data:" not in doc
            assert ":class:" not in doc


def test_simulate_prints_every_whole_world_metric_the_docs_name(capsys):
    """README and docs/scenarios.md name them; a diverged filter shows in the NEES line."""
    code, out, _ = run(capsys, "simulate", "paper-7", "--planner", "lawnmower", "--steps", "20")
    assert code == 0
    labels = [line[:20].strip() for line in out.splitlines()]
    for label in ("mapped", "world uncertainty", "world error", "map RMSE", "robot RMSE"):
        assert label in labels
    assert "path length" in labels
    assert "landmark NEES" in labels
    assert "90 % mapped at step" in out or "never 90 % mapped" in out
