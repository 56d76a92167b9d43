"""The command line's flags: --objective everywhere a planner runs, --steps-left and its
deprecated alias, refused searches, and messages a new user can read."""

from __future__ import annotations

import json

import pytest

from activeslam.cli import main


def run(capsys, *argv):
    code = main(list(argv))
    captured = capsys.readouterr()
    return code, captured.out, captured.err


@pytest.mark.parametrize("objective", [["--objective", "logdet"], ["-o", "objective=logdet"]])
def test_simulate_takes_an_objective(capsys, objective):
    argv = ["simulate", "paper-3", "--planner", "greedy", "--steps", "4", "--json"]
    code, out, _ = run(capsys, *argv, *objective)
    assert code == 0
    code, by_trace, _ = run(capsys, *argv)
    assert json.loads(out)["control_indices"] != json.loads(by_trace)["control_indices"]


@pytest.mark.parametrize(
    ("argv", "message"),
    [
        (["--planner", "circular", "--objective", "trace"], "planner 'circular' minimises no objective"),
        (["--planner", "greedy", "--objective", "nope"], "unknown objective 'nope'"),
        (["--planner", "greedy", "--objective", "trace", "-o", "objective=trace"], "give the objective once"),
        (["--planner", "mpc"], "evaluates 1.08e+24 nodes, over the limit max_nodes"),
    ],
)
def test_bad_planner_settings_are_one_line(capsys, argv, message):
    code, _, err = run(capsys, "simulate", "paper-3", *argv, "--steps", "50")
    assert code == 2
    assert message in err
    assert len(err.strip().splitlines()) == 1


def test_filter_update_sets_the_filter_and_a_bad_one_is_one_line(capsys):
    argv = ["simulate", "paper-3", "--planner", "greedy", "--steps", "30", "--json"]
    code, standard, _ = run(capsys, *argv)
    assert code == 0
    code, default, _ = run(capsys, *argv, "--filter-update", "standard")
    assert code == 0
    untimed = [
        {k: v for k, v in json.loads(out).items() if k != "planning_seconds"} for out in (default, standard)
    ]
    assert untimed[0] == untimed[1]
    code, invariant, _ = run(capsys, *argv, "--filter-update", "invariant")
    assert code == 0
    assert json.loads(invariant)["scenario"] == "paper-3 [invariant]"
    assert json.loads(invariant)["est_poses"] != json.loads(standard)["est_poses"]
    code, _, err = run(capsys, "simulate", "paper-3", "--planner", "greedy", "--filter-update", "fej")
    assert code == 2
    assert "--filter-update must be one of 'standard', 'iterated', 'invariant', got 'fej'" in err
    assert len(err.strip().splitlines()) == 1


def test_plan_takes_steps_left_and_says_what_the_default_means(capsys):
    code, out, _ = run(capsys, "plan", "paper-3", "--planner", "greedy")
    assert code == 0
    assert "50 steps left (the scenario's whole run; set --steps-left N)" in out
    code, out, _ = run(capsys, "plan", "paper-3", "--planner", "greedy", "--steps-left", "1")
    assert "1 step left\n" in out
    code, _, err = run(capsys, "plan", "paper-3", "--planner", "mpc")
    assert code == 2
    assert "--steps-left" in err


def test_horizon_is_a_deprecated_alias_of_steps_left(capsys):
    code, out, err = run(capsys, "plan", "paper-3", "--planner", "mpc", "--horizon", "3", "--json")
    assert code == 0
    assert json.loads(out)["steps_left"] == 3
    assert "--horizon is deprecated" in err
    code, _, err = run(capsys, "plan", "paper-3", "--planner", "mpc", "--horizon", "3", "--steps-left", "3")
    assert code == 2
    assert "give --steps-left only" in err


def test_simulate_json_has_the_final_belief(capsys):
    code, out, _ = run(capsys, "simulate", "paper-7", "--planner", "circular", "--steps", "5", "--json")
    assert code == 0
    belief = json.loads(out)["final_belief"]
    assert len(belief["robot"]["mean"]) == 3
    assert [len(row) for row in belief["robot"]["cov"]] == [3, 3, 3]
    assert [lm["id"] for lm in belief["landmarks"]] == list(range(7))
    assert all(len(lm["mean"]) == 2 and len(lm["cov"]) == 2 for lm in belief["landmarks"])


def test_nees_needs_a_planner_and_explains_the_target(capsys):
    code, _, err = run(capsys, "nees", "paper-3")
    assert code == 2
    assert err.splitlines() == [
        "activeslam nees: error: the following arguments are required: --planner "
        "(see: activeslam nees --help)"
    ]
    code, out, _ = run(capsys, "nees", "paper-3", "--planner", "circular", "--runs", "3", "--steps", "3")
    assert code == 0
    assert "a consistent filter averages 3, the pose's dimension" in out
