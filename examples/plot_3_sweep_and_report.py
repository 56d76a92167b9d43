"""
A sweep and its report
======================

A sweep is a grid of runs: here two planners on one scenario over six seeds, stored in an
in-memory results store (a file path keeps them, and a killed sweep resumes). The report
pairs the planners on their common seeds; its figures are those ``activeslam report``
writes.
"""

import matplotlib.pyplot as plt

from activeslam.executors import run_sweep
from activeslam.report import Report, format_report, report_figures
from activeslam.store import ResultStore
from activeslam.sweepfile import sweep_from_tables

sweep = sweep_from_tables(
    {
        "scenarios": ["paper-3"],
        "steps": [20],
        "seeds": 6,
        "planners": [{"name": "circular", "options": {"index": 2}}, "greedy"],
        "report": {"baseline": "circular", "metric": "trace_per_state"},
    },
    name="example",
)
with ResultStore(":memory:") as store:
    run_sweep(sweep, store, workers=1)
    outcomes = store.outcomes()
report = Report.of(outcomes, metric="trace_per_state", baseline="circular")
print(format_report(report, title=sweep.name))
for figure in report_figures(report).values():
    plt.figure(figure)  # hand the report's figures to pyplot, which the gallery shows
