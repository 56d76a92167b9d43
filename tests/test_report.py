"""The report: groups, intervals, paired differences on common seeds, failures, errors."""

from __future__ import annotations

import json
from dataclasses import replace

import numpy as np
import pytest
from scipy import stats

from activeslam import ConfigurationError
from activeslam.cli import main
from activeslam.executors import run_sweep
from activeslam.metrics import DEFAULT_PRIOR_STD
from activeslam.report import Report, format_report, mean_ci, paired, report_figures, tables_digest
from activeslam.runs import RunFailure, RunSpec, RunSummary
from activeslam.store import ResultStore
from activeslam.sweepfile import sweep_from_tables
from helpers import variant_scenario
from test_simulate import DISCOVERING, GOOD
from tolerances import EXACT_TOLERANCE

TABLES = '{"run":{"steps":3}}'


def summary(planner, seed, value, *, options=(), objective="trace", steps=3):
    spec = RunSpec("s", planner, options, steps, seed, objective, TABLES)
    return RunSummary(
        spec=spec,
        final_trace=value,
        final_trace_per_state=value / 5,
        trace_per_state=[1.0, 0.5, 0.3, value / 5],
        decision_seconds=[0.001 * (seed + 1)] * 3,
        final_objectives={"trace": value, "trace_per_state": value / 5, "logdet": -value},
        states=5,
    )


def outcomes():
    base = [summary("circular", s, v, options=(("index", 2),)) for s, v in enumerate([4.0, 5.0, 6.0, 5.5])]
    better = [summary("greedy", s, v) for s, v in enumerate([3.0, 4.5, 6.5])]  # seed 3 missing
    failed = RunFailure(RunSpec("s", "greedy", (), 3, 3, "trace", TABLES), "RuntimeError: no")
    return [*base, *better, failed]


def test_rows_are_means_with_t_intervals_and_median_decision_times():
    report = Report.of(outcomes())
    rows = {r["planner"]: r for r in report.rows()}
    assert set(rows) == {"circular(index=2)", "greedy"}
    greedy = rows["greedy"]
    assert (greedy["runs"], greedy["failed"]) == (3, 1)
    assert greedy["mean"] == pytest.approx(14 / 3)
    low, high = stats.t.interval(0.95, 2, loc=14 / 3, scale=stats.sem([3.0, 4.5, 6.5]))
    assert greedy["ci95"] == pytest.approx([low, high])
    assert greedy["median_decision_seconds"] == pytest.approx(0.002)
    assert report.to_dict()["failures"][0]["error"] == "RuntimeError: no"


def test_paired_differences_use_the_common_seeds_and_the_baseline_by_name_or_label():
    for baseline in ("circular", "circular(index=2)"):
        (row,) = Report.of(outcomes(), baseline=baseline).comparisons()
        assert (row["planner"], row["baseline"], row["seeds"]) == ("greedy", "circular(index=2)", 3)
        assert row == {**row, **paired(row["comparison"], [3.0, 4.5, 6.5], [4.0, 5.0, 6.0])}
        assert row["win_rate"] == pytest.approx(2 / 3)
        assert row["mean_difference"] == pytest.approx(np.mean([-1.0, -0.5, 0.5]))


def test_the_metric_is_the_runs_objective_or_any_stored_one():
    report = Report.of(outcomes(), metric="logdet")
    assert {r["planner"]: r["mean"] for r in report.rows()}["greedy"] == pytest.approx(-14 / 3)
    logdet = summary("greedy", 0, 2.0, objective="logdet")
    (row,) = Report.of([logdet]).rows()
    assert (row["objective"], row["mean"]) == ("logdet", -2.0)
    assert row["ci95"] == [None, None]  # one run: no interval


def test_relative_differences_keep_the_sign_of_the_difference():
    assert paired("a vs b", [-12.0], [-10.0])["mean_relative_difference"] == pytest.approx(-0.2)


def test_bad_metric_or_baseline_is_a_clear_error():
    with pytest.raises(ConfigurationError, match=r"metric 'mse' is not stored.*logdet"):
        Report.of(outcomes(), metric="mse")
    with pytest.raises(ConfigurationError, match=r"baseline 'mpc' is none of the stored planners: circular"):
        Report.of(outcomes(), baseline="mpc")


def test_the_text_report(tmp_path, capsys):
    text = format_report(Report.of(outcomes(), baseline="circular"), title="t")
    assert text.startswith("t: 8 runs, 1 failed; metric: each run's own objective")
    assert "Paired against circular" in text
    assert "greedy on s, 3 steps, seed 3: RuntimeError: no" in text
    db = tmp_path / "r.sqlite"
    with ResultStore(db) as store:
        for outcome in outcomes():
            store.put(outcome)
    assert main(["report", str(db), "--metric", "mse"]) == 2
    err = capsys.readouterr().err
    assert err.startswith("activeslam report: error: metric 'mse' is not stored")
    assert len(err.strip().splitlines()) == 1
    assert main(["report", str(db)]) == 0
    assert "No baseline" in capsys.readouterr().out


def test_scenarios_that_share_a_name_but_not_their_content_are_reported_apart():
    quiet, noisy = '{"run":{"steps":3},"sensor":{"noise":1}}', '{"run":{"steps":3},"sensor":{"noise":9}}'

    def run(tables, seed, value, name="world"):
        spec = RunSpec(name, "greedy", (), 3, seed, "trace", tables)
        return replace(summary("greedy", seed, value), spec=spec)

    runs = [run(quiet, s, 1.0 + s) for s in range(3)] + [run(noisy, s, 100.0 + s) for s in range(3)]
    runs.append(run(quiet, 0, 7.0, name="other"))  # one content under its name: the plain name
    rows = Report.of(runs).rows()
    labels = {r["scenario"]: r for r in rows}
    quiet_label = "world#" + tables_digest(quiet)[:6]
    noisy_label = "world#" + tables_digest(noisy)[:6]
    assert set(labels) == {quiet_label, noisy_label, "other"}
    assert labels[quiet_label]["mean"] == pytest.approx(2.0)
    assert labels[noisy_label]["mean"] == pytest.approx(101.0)
    assert labels[noisy_label]["scenario_sha256"] == tables_digest(noisy)
    assert labels["other"]["scenario_sha256"] == tables_digest(quiet)
    text = format_report(Report.of(runs))
    assert quiet_label in text
    assert noisy_label in text


def test_two_scenario_files_of_one_name_in_a_sweep_are_two_groups(tmp_path, capsys):
    for folder, noise in (("a", [0.1, 0.01]), ("b", [0.5, 0.05])):
        (tmp_path / folder).mkdir()
        variant_scenario(tmp_path / folder / "world.toml", "paper-3", sensor={"noise_std": noise})
    sweep = tmp_path / "study.toml"
    sweep.write_text(
        'scenarios = ["a/world.toml", "b/world.toml"]\nplanners = ["greedy"]\nsteps = 3\nseeds = 2\n'
    )
    db = tmp_path / "r.sqlite"
    assert main(["sweep", str(sweep), "--db", str(db), "--workers", "1", "--json"]) == 0
    assert json.loads(capsys.readouterr().out)["ran"] == 4
    assert main(["report", str(db), "--json"]) == 0
    rows = json.loads(capsys.readouterr().out)["rows"]
    assert len(rows) == 2
    assert all(r["scenario"].startswith("world#") and r["runs"] == 2 for r in rows)
    assert rows[0]["scenario"] != rows[1]["scenario"]
    assert rows[0]["mean"] != rows[1]["mean"]


def mapped_summary(planner, seed, mapped, world_uncertainty):
    """A run of a world of 4 landmarks that mapped ``mapped`` of them."""
    return replace(
        summary(planner, seed, 1.0), mapped=mapped, landmarks=4, final_world_uncertainty=world_uncertainty
    )


def test_the_mapped_fraction_and_world_uncertainty_as_a_metric():
    runs = [mapped_summary("greedy", 0, 4, 2.0), mapped_summary("greedy", 1, 2, 6.0)]
    runs += [mapped_summary("circular", 0, 1, 9.0), mapped_summary("circular", 1, 1, 11.0)]
    report = Report.of(runs, metric="world_uncertainty", baseline="circular")
    rows = {r["planner"]: r for r in report.rows()}
    assert rows["greedy"]["mean_mapped_fraction"] == pytest.approx(0.75)  # (4/4 + 2/4) / 2
    assert rows["circular"]["mean_mapped_fraction"] == pytest.approx(0.25)
    assert rows["greedy"]["mean"] == pytest.approx(4.0)
    (row,) = report.comparisons()
    assert row["mean_difference"] == pytest.approx(np.mean([2.0 - 9.0, 6.0 - 11.0]))
    assert "75.0 %" in format_report(report)


def test_the_text_report_never_rounds_a_mapped_fraction_up_to_all():
    """1999 of 2000 landmarks is 99.95 %: shown as 99.9 %, so that "100 %" means every one."""
    runs = [
        replace(summary("greedy", 0, 1.0), mapped=1999, landmarks=2000),
        replace(summary("circular", 0, 1.0), mapped=2000, landmarks=2000),
    ]
    lines = format_report(Report.of(runs)).splitlines()
    (greedy,) = [line for line in lines if " greedy " in line and line.rstrip().endswith("%")]
    (circular,) = [line for line in lines if " circular " in line and line.rstrip().endswith("%")]
    assert greedy.rstrip().endswith("99.9 %")
    assert circular.rstrip().endswith("100 %")


def test_a_world_metric_of_runs_stored_without_it_is_a_clear_error():
    (row,) = Report.of([summary("greedy", 0, 1.0)]).rows()
    assert row["mean_mapped_fraction"] is None
    stored_before = r"metric 'world_uncertainty' is not stored .*schema version 5"
    with pytest.raises(ConfigurationError, match=stored_before):
        Report.of([summary("greedy", 0, 1.0)], metric="world_uncertainty")


def test_coverage_is_of_the_runs_stored_with_their_counts_per_step():
    counted = replace(mapped_summary("greedy", 1, 2, 1.0), series={"mapped_per_step": [0, 1, 2, 2]})
    empty_world = replace(
        summary("greedy", 2, 1.0), series={"mapped_per_step": [0, 0, 0, 0]}, mapped=0, landmarks=0
    )
    (group,) = Report.of([counted, mapped_summary("greedy", 0, 4, 1.0), empty_world]).groups
    np.testing.assert_array_equal(group.coverage(), [[0.0, 0.25, 0.5, 0.5]])
    (before,) = Report.of([mapped_summary("greedy", 0, 4, 1.0)]).groups
    assert before.coverage() is None


def test_report_out_draws_the_mapped_fraction_over_time_of_a_sweep(tmp_path, capsys):
    scenario = tmp_path / "discovering.toml"
    scenario.write_text(DISCOVERING, encoding="utf-8")
    planners = ["greedy", {"name": "circular", "options": {"index": 0}}]
    sweep = sweep_from_tables({"scenarios": [str(scenario)], "planners": planners, "steps": 5, "seeds": 2})
    db = tmp_path / "r.sqlite"
    with ResultStore(db) as store:
        run_sweep(sweep, store, in_process=True)
        outcomes = store.outcomes()
    out = tmp_path / "out"
    assert main(["report", str(db), "--out", str(out)]) == 0
    assert "distribution.png, trace.png, coverage.png and distance.png written to" in capsys.readouterr().out
    assert (out / "coverage.png").read_bytes().startswith(b"\x89PNG")
    report = Report.of(outcomes)
    (ax,) = report_figures(report)["coverage.png"].axes
    assert sorted(line.get_label() for line in ax.lines) == ["circular(index=0)", "greedy"]
    for line in ax.lines:  # the hand-worked run of DISCOVERING, on every seed: no band
        np.testing.assert_allclose(line.get_ydata(), np.array([1, 1, 1, 2, 2, 2]) / 3, atol=EXACT_TOLERANCE)
    assert [row["mean_mapped_fraction"] for row in report.rows()] == pytest.approx([2 / 3, 2 / 3])


def test_report_out_draws_the_mapped_fraction_and_the_world_error_against_the_distance_travelled(tmp_path):
    """DISCOVERING's robot travels 0.5 m a step on every seed and planner (one control): at a
    distance d each run is at step ⌈d / 0.5⌉, with the hand-worked counts and, its truth
    exact, the world error of its one or two unmapped landmarks at 2·prior_std² each."""
    scenario = tmp_path / "discovering.toml"
    scenario.write_text(DISCOVERING, encoding="utf-8")
    planners = ["greedy", {"name": "circular", "options": {"index": 0}}]
    sweep = sweep_from_tables({"scenarios": [str(scenario)], "planners": planners, "steps": 5, "seeds": 2})
    with ResultStore(tmp_path / "r.sqlite") as store:
        run_sweep(sweep, store, in_process=True)
        report = Report.of(store.outcomes())
    mapped, uncertainty, error = report_figures(report)["distance.png"].axes
    assert [ax.get_ylabel() for ax in (mapped, uncertainty, error)] == [
        "mapped fraction",
        "world uncertainty [m²]",
        "world error [m²]",
    ]
    unmapped = 2 * DEFAULT_PRIOR_STD**2
    for ax, per_step in [
        (mapped, np.array([1, 1, 1, 2, 2, 2]) / 3),
        (error, np.array([2, 2, 2, 1, 1, 1]) * unmapped),
    ]:
        assert sorted(line.get_label() for line in ax.lines) == ["circular(index=0)", "greedy"]
        for line in ax.lines:
            distances = line.get_xdata()
            assert (distances[0], distances[-1]) == pytest.approx((0.0, 2.5), abs=EXACT_TOLERANCE)
            steps = distances / 0.5
            between = np.abs(steps - np.round(steps)) > 1e-6  # clear of a step's end
            np.testing.assert_allclose(
                line.get_ydata()[between], per_step[np.ceil(steps[between]).astype(int)], atol=EXACT_TOLERANCE
            )
    assert uncertainty.get_yscale() == error.get_yscale() == "log"


def test_runs_that_a_travel_budget_ends_at_their_own_steps_are_stored_and_reported(tmp_path):
    """GOOD's truth made noisy with a 7.5 m budget (as in test_simulate's max_distance test):
    each seed ends at its own step, well before the 50 asked for. The store reads every run
    back with its series (one entry per step it ran), and the report draws its bands up to
    the shortest run."""
    run_table = "[run]\nsteps = 20\ntruth_noise = false"
    budgeted = GOOD.replace(run_table, "[run]\nsteps = 50\ntruth_noise = true") + "max_distance = 7.5\n"
    scenario = tmp_path / "budgeted.toml"
    scenario.write_text(budgeted, encoding="utf-8")
    sweep = sweep_from_tables(
        {"scenarios": [str(scenario)], "planners": [{"name": "circular"}], "steps": 50, "seeds": 4}
    )
    db = tmp_path / "r.sqlite"
    with ResultStore(db) as store:
        run_sweep(sweep, store, in_process=True)
        summaries = [o for o in store.outcomes() if isinstance(o, RunSummary)]
    lengths = [len(s.trace_per_state) for s in summaries]
    assert len(summaries) == 4
    assert len(set(lengths)) > 1
    assert max(lengths) < 51
    for summary, length in zip(summaries, lengths, strict=True):
        assert {len(values) for values in summary.series.values()} == {length}
    (ax,) = report_figures(Report.of(summaries))["trace.png"].axes
    assert {len(line.get_xdata()) for line in ax.lines} == {min(lengths)}
    assert f"at most 50 steps (ended at {min(lengths) - 1}–{max(lengths) - 1})" in ax.get_title()
    assert main(["report", str(db), "--out", str(tmp_path / "out")]) == 0


def test_the_truth_metrics_are_report_metrics_with_the_same_statistics():
    def scored(planner, seed, error, steps_to_90):
        return replace(
            mapped_summary(planner, seed, 4, 1.0),
            world_error=error,
            steps_to_90=steps_to_90,
            distance_to_90=None if steps_to_90 is None else 0.5 * steps_to_90,
        )

    runs = [scored("greedy", 0, 2.0, 1), scored("greedy", 1, 4.0, 3)]
    runs += [scored("circular", 0, 5.0, 2), scored("circular", 1, 9.0, None)]
    report = Report.of(runs, metric="world_error", baseline="circular")
    rows = {r["planner"]: r for r in report.rows()}
    mean, low, high = mean_ci([2.0, 4.0])
    assert low < 0  # the t-interval reaches below 0; a squared error cannot
    assert (rows["greedy"]["mean"], rows["greedy"]["ci95"]) == (
        pytest.approx(mean),
        pytest.approx([0.0, high]),
    )
    (row,) = report.comparisons()
    assert row["mean_difference"] == pytest.approx(np.mean([2.0 - 5.0, 4.0 - 9.0]))
    by_distance = {r["planner"]: r for r in Report.of(runs, metric="distance_to_90").rows()}
    assert by_distance["greedy"]["mean"] == pytest.approx(1.0)
    assert by_distance["circular"]["mean"] is None  # a run that never mapped 90 %: no mean
    by_steps = Report.of(runs, metric="steps_to_90")
    assert {r["planner"]: r["mean"] for r in by_steps.rows()}["greedy"] == 2.0
    assert "metric: steps_to_90\n" in format_report(by_steps)  # of the whole run, not its last step
    assert "metric: world_error at the last step" in format_report(report)


def test_a_truth_metric_of_runs_stored_before_version_8_is_a_clear_error():
    with pytest.raises(ConfigurationError, match=r"metric 'world_error' is not stored .*schema version 8"):
        Report.of([mapped_summary("greedy", 0, 4, 1.0)], metric="world_error")


# --- issue 25: labels, the default metric, intervals, the objective column ---------------


def test_the_sweep_files_labels_name_the_planners_and_the_baseline(tmp_path, capsys):
    sweep = tmp_path / "labelled.toml"
    sweep.write_text(
        'scenarios = ["paper-3"]\nseeds = 2\nsteps = 3\n'
        'planners = [{ name = "hybrid", options = { horizon = 2 }, label = "N0 = 2" }, '
        '{ name = "circular", options = { index = 1 } }]\n',
        encoding="utf-8",
    )
    db = tmp_path / "r.sqlite"
    assert main(["sweep", str(sweep), "--db", str(db), "--in-process"]) == 0
    capsys.readouterr()
    assert main(["report", str(db), "--baseline", "N0 = 2", "--json"]) == 0
    data = json.loads(capsys.readouterr().out)
    assert {r["planner"] for r in data["rows"]} == {"N0 = 2", "circular(index=1)"}
    assert {r["configured"] for r in data["rows"]} == {"hybrid(horizon=2)", "circular(index=1)"}
    assert [(p["planner"], p["baseline"]) for p in data["paired"]] == [("circular(index=1)", "N0 = 2")]
    assert main(["report", str(db), "--baseline", "hybrid(horizon=2)"]) == 0  # its own label too
    text = capsys.readouterr().out
    assert "Paired against hybrid(horizon=2)" in text
    assert "N0 = 2" in text
    assert "hybrid(horizon=2)  " not in text  # the table names it by its label


def test_a_sweep_files_report_baseline_may_be_a_label():
    tables = {
        "scenarios": ["paper-3"],
        "seeds": 1,
        "planners": [{"name": "hybrid", "options": {"horizon": 2}, "label": "N0 = 2"}, "greedy"],
        "report": {"baseline": "N0 = 2"},
    }
    assert sweep_from_tables(tables).baseline == "N0 = 2"


def test_the_default_metric_is_a_whole_world_one_when_some_runs_left_landmarks_unmapped():
    def mapping(planner, seed, trace, mapped, world_uncertainty):
        return replace(
            summary(planner, seed, trace),
            mapped=mapped,
            landmarks=4,
            final_world_uncertainty=world_uncertainty,
        )

    runs = [mapping("greedy", s, 2.0 + s, 1, 302.0 + s) for s in range(2)]  # 1 of 4 mapped: a small trace
    runs += [mapping("explore", s, 10.0 + s, 4, 10.0 + s) for s in range(2)]
    report = Report.of(runs, metric=None)
    assert report.metric == "world_uncertainty"  # world_error is not stored with these runs
    assert "2 of the 4 runs left landmarks unmapped" in report.why_metric
    assert "metric: world_uncertainty at the last step (the default, as 2 of the 4" in format_report(report)
    scored = [replace(r, world_error=r.final_world_uncertainty) for r in runs]
    assert Report.of(scored, metric=None).metric == "world_error"  # the truth-scored one where stored
    everything = [mapping("explore", s, 10.0, 4, 10.0) for s in range(2)]
    assert Report.of(everything, metric=None).metric == "objective"  # all mapped: each run's own
    by_own = {r["planner"]: r["mean"] for r in Report.of(runs).rows()}
    assert by_own["greedy"] < by_own["explore"]  # the trap: the own objective ranks greedy first
    by_world = {r["planner"]: r["mean"] for r in report.rows()}
    assert by_world["explore"] < by_world["greedy"]


def test_intervals_of_metrics_that_cannot_be_negative_stop_at_0_and_the_report_says_so():
    runs = [summary("greedy", s, v) for s, v in enumerate([0.1, 0.2, 4.0])]
    _, low, _ = mean_ci([0.1, 0.2, 4.0])
    assert low < 0
    for metric in ("trace", "trace_per_state", "objective"):
        (row,) = Report.of(runs, metric=metric).rows()
        assert row["ci95"][0] == 0.0, metric
    (row,) = Report.of(runs, metric="logdet").rows()  # a log-determinant may be negative
    assert row["ci95"][0] < 0
    report = Report.of(runs)
    assert report.to_dict()["intervals"] in format_report(report)


def test_a_planner_that_minimises_no_objective_has_none_in_the_table():
    text = format_report(Report.of(outcomes(), baseline="circular"))
    rows = [line.split() for line in text.splitlines() if line.startswith("s ")]
    assert {row[3]: row[2] for row in rows} == {"circular(index=2)": "—", "greedy": "trace"}


def test_a_band_of_a_share_stays_within_0_and_100_percent_and_is_not_drawn_where_runs_agree():
    from activeslam.plot import coverage_band_figure

    spread = np.array([[0.0, 0.1, 1.0, 1.0], [0.0, 0.9, 0.95, 1.0], [0.0, 0.5, 1.0, 1.0]])
    (ax,) = coverage_band_figure({"panel": {"a": spread}}).axes
    (band,) = ax.collections
    ys = np.concatenate([path.vertices[:, 1] for path in band.get_paths()])
    assert ys.min() >= 0.0
    assert ys.max() <= 1.0
    agree = np.array([[0.0, 1.0, 1.0], [0.0, 1.0, 1.0]])
    (ax,) = coverage_band_figure({"panel": {"a": agree}}).axes
    assert not ax.collections  # flat: the runs agree at every step, no band at all
