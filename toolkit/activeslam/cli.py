"""The ``activeslam`` command: tables and figures for people, ``--json`` for machines."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import threading
from collections.abc import Iterator, Sequence
from concurrent.futures import Executor
from contextlib import ExitStack, contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from . import __version__
from .errors import ActiveSlamError, ConfigurationError
from .lookahead_value import RegretRecorder
from .metrics import nees_interval
from .observers import Observer, OnStep
from .options import Option, integer, parse_option, real_number
from .registry import Registry, default_registry
from .runs import planner_takes_objective
from .scenario import Scenario, builtin_scenarios, load_scenario, with_filter_update
from .simulate import Run, simulate
from .sweepfile import MAX_SEED
from .trajectories import TRAJECTORY_FILES


def _options(pairs: Sequence[str]) -> dict[str, Any]:
    options: dict[str, Any] = {}
    for text in pairs:
        key, value = parse_option(text)
        if key in options:
            raise ConfigurationError(f"option {key!r} is given twice")
        options[key] = value
    return options


def _print_table(rows: list[list[str]], header: list[str]) -> None:
    widths = [max(len(str(cell)) for cell in column) for column in zip(header, *rows, strict=True)]
    for row in [header, ["-" * w for w in widths], *rows]:
        print("  ".join(str(cell).ljust(w) for cell, w in zip(row, widths, strict=True)).rstrip())


def _check_seeds(args: argparse.Namespace, count: int = 1) -> None:
    """``--seed`` (and the ``count - 1`` seeds after it) within ``0 … 2⁶³ − 1``, the seeds a
    results store can keep, checked before any work."""
    integer("--seed", args.seed, minimum=0, maximum=MAX_SEED - max(count - 1, 0))


def _check_writable(option: str, target: Path, *, files: Sequence[str] = ()) -> None:
    """Fail before the work, not after it: ``option``'s ``target`` can be written, a file or,
    given the ``files`` it gets, a folder (created with its parents where missing)."""
    if files:
        if target.exists() and not target.is_dir():
            raise ConfigurationError(f"{option} {target}: not a folder")
        for name in files:
            file = target / name
            if file.is_dir() or (file.exists() and not os.access(file, os.W_OK)):
                raise ConfigurationError(f"{option} {target}: {file} cannot be written")
        folder = target
    else:
        if target.is_dir() or (target.exists() and not os.access(target, os.W_OK)):
            raise ConfigurationError(f"{option} {target}: cannot be written (a folder, or read-only)")
        folder = target.parent
    existing = next(p for p in [folder, *folder.parents] if p.exists())
    if not existing.is_dir():
        raise ConfigurationError(f"{option} {target}: {existing} is a file, not a folder")
    if not os.access(existing, os.W_OK | os.X_OK):
        raise ConfigurationError(f"{option} {target}: cannot write in {existing}")


@contextmanager
def _writing(option: str, target: Path) -> Iterator[None]:
    """Writing the outputs of ``option``: an OS error (the disk full, say) as one line."""
    try:
        yield
    except OSError as exc:
        raise ActiveSlamError(f"{option} {target}: cannot be written: {exc}") from None


def _progress_wanted(args: argparse.Namespace) -> bool:
    return not args.json and sys.stderr.isatty()


def _option_record(option: Option) -> dict[str, Any]:
    """An option as JSON, from its declaration: a default only where it has one
    (``required`` says which), its type and bounds or choices, and its one-line doc."""
    record: dict[str, Any] = {"name": option.name, "required": option.required}
    if not option.required:
        record["default"] = _jsonable(option.default)
    return record | _jsonable(option.constraints()) | {"description": option.doc}


def _option_text(option: Option) -> str:
    """An option's line in the listing for people: its doc, then what it takes (a factory
    that declares nothing has only names and defaults)."""
    if option.kind == "any":
        return "(not declared: see the component's own documentation)"
    takes = option.describe()
    return f"{option.doc} [{takes}]" if takes and option.doc else option.doc or takes


def _jsonable(value: Any) -> Any:
    """``value`` as strict JSON holds it: numpy values as Python ones, tuples as lists,
    non-finite floats as ``None``, anything else JSON has no type for as its text."""
    if isinstance(value, np.ndarray | np.generic):
        value = value.tolist()
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if value is None or isinstance(value, bool | int | str):
        return value
    if isinstance(value, dict):
        return {key: _jsonable(v) for key, v in value.items()}
    if isinstance(value, list | tuple):
        return [_jsonable(v) for v in value]
    return repr(value)


def _json(value: Any, indent: int | None = None) -> str:
    """Strict JSON of a command's output: NaN and ±Infinity written as ``null``."""
    return json.dumps(_jsonable(value), indent=indent, allow_nan=False)


def command_plugins(args: argparse.Namespace, registry: Registry) -> int:
    """List every component with kind, name, origin, description and options."""
    entries: list[dict[str, Any]] = [
        {
            "kind": e.kind,
            "name": e.spec.name,
            "origin": e.origin,
            "description": e.spec.description,
            "options": registry.options(e.spec),
        }
        for e in registry.listing()
    ]
    if args.json:
        print(_json([e | {"options": [_option_record(o) for o in e["options"]]} for e in entries], indent=2))
        return 0
    rows = []
    for e in entries:
        rows.append([e["kind"], e["name"], e["origin"], e["description"]])
        for option in e["options"]:
            if option.required:
                default = "(required)"
            elif option.default is None:
                default = "(unset)"
            else:
                default = f"= {json.dumps(_jsonable(option.default))}"
            rows.append(["", f"  {option.name} {default}", "", _option_text(option)])
    _print_table(rows, ["kind", "name / option", "origin", "description"])
    return 0


def _planner(args: argparse.Namespace, registry: Registry) -> Any:
    """The planner of ``--planner``, ``-o`` and ``--objective`` (given twice is an error)."""
    options = _options(args.option)
    if args.objective is not None:
        if "objective" in options:
            raise ConfigurationError("give the objective once: --objective or -o objective=…, not both")
        options["objective"] = args.objective
    if "objective" in options and not planner_takes_objective(args.planner, registry):
        raise ConfigurationError(f"planner {args.planner!r} minimises no objective; drop --objective")
    return registry.create("planner", args.planner, **options)


def _scenario(args: argparse.Namespace, registry: Registry) -> Scenario:
    """The scenario ``SCENARIO`` of ``args``, its filter's update set by ``--filter-update`` if given."""
    scenario = load_scenario(args.scenario, registry=registry)
    if args.filter_update is None:
        return scenario
    return with_filter_update(scenario, args.filter_update, field="--filter-update", registry=registry)


def _simulated(args: argparse.Namespace, registry: Registry, **settings: Any) -> tuple[Scenario, Run]:
    """The scenario of ``args`` and one closed-loop run of its planner on it (``settings``:
    further keywords of :func:`~activeslam.simulate.simulate`)."""
    scenario = _scenario(args, registry)
    planner = _planner(args, registry)
    run = simulate(
        scenario, planner, steps=args.steps, seed=args.seed, progress=_progress_wanted(args), **settings
    )
    return scenario, run


def command_simulate(args: argparse.Namespace, registry: Registry) -> int:
    """Run one closed-loop simulation."""
    _check_seeds(args)
    if args.plot:
        _check_writable("--plot", Path(args.plot))
    if args.trajectory:
        _check_writable("--trajectory", Path(args.trajectory), files=TRAJECTORY_FILES)
    observers: list[Observer] = []
    if args.regret_horizon is not None:
        observers.append(RegretRecorder(integer("--regret-horizon", args.regret_horizon, minimum=1)))
    scenario, run = _simulated(args, registry, observers=observers)
    if args.plot:
        from .plot import run_figure, save_figure

        with _writing("--plot", Path(args.plot)):
            given = "bounds" in scenario.document.get("world", {})
            figure = run_figure(run, sensor=scenario.sensor, bounds=scenario.bounds if given else None)
            save_figure(figure, args.plot)
    if args.trajectory:
        with _writing("--trajectory", Path(args.trajectory)):
            run.write_tum(args.trajectory)
    if args.json:
        print(_json(run.to_dict()))
        return 0
    print(
        f"scenario {scenario.name} ({scenario.source}), planner {run.planner}, "
        f"seed {run.seed}, {run.controls.shape[0]} steps"
    )
    print(f"final trace(P)      {run.final_trace:.6g}")
    print(f"final trace(P)/M    {run.final_trace_per_state:.6g}   (M = {run.states[-1]} states)")
    print(f"final pose error    {_pose_error(run)}")
    for line in _world_lines(run):
        print(line)
    if run.regret is not None:
        regret = [r.regret for r in run.regret]
        differ = sum(r.differs for r in run.regret)
        print(
            f"greedy's regret     mean {np.mean(regret):.3g}, max {np.max(regret):.3g} at horizon "
            f"{args.regret_horizon}; first control differs at {differ} of {len(regret)} decisions"
        )
    if args.plot:
        print(f"figure written to   {args.plot}")
    if args.trajectory:
        print(f"trajectories in     {args.trajectory}: {', '.join(TRAJECTORY_FILES)}")
    return 0


def command_animate(args: argparse.Namespace, registry: Registry) -> int:
    """Run one closed-loop simulation and write it as an animation, one frame per step."""
    from .plot import animate, check_animation_settings

    check_animation_settings(args.out, fps=args.fps, dpi=args.dpi, every=args.every)  # before the run
    _check_seeds(args)
    beliefs: list[Any] = []
    scenario, run = _simulated(args, registry, observers=[OnStep(lambda k, belief: beliefs.append(belief))])
    frames = animate(
        run,
        beliefs,
        args.out,
        sensor=scenario.sensor,
        objective=args.objective or _options(args.option).get("objective"),
        registry=registry,
        fps=args.fps,
        dpi=args.dpi,
        every=args.every,
        progress=_progress_wanted(args),
    )
    if args.json:
        print(_json({"out": args.out, "frames": frames, **run.to_dict()}))
        return 0
    print(f"animation written to {args.out}: {frames} frames of {run.planner} on {scenario.name}")
    return 0


def _steps(count: int) -> str:
    return f"{count} step{'' if count == 1 else 's'}"


def command_plan(args: argparse.Namespace, registry: Registry) -> int:
    """One decision from the scenario's initial belief with ``--steps-left`` steps left."""
    from .simulate import initial_belief

    if args.horizon is not None:
        print(
            "activeslam plan: warning: --horizon is deprecated and will be removed in 0.3; "
            "it means --steps-left (a planner's N0 is -o horizon=N)",
            file=sys.stderr,
        )
        if args.steps_left is not None:
            raise ConfigurationError("give --steps-left only (--horizon is its deprecated alias)")
    _check_seeds(args)
    scenario = _scenario(args, registry)
    planner = _planner(args, registry)
    given = args.steps_left if args.steps_left is not None else args.horizon
    steps_left = scenario.steps if given is None else given
    if steps_left < 1:
        raise ConfigurationError(f"--steps-left must be at least 1, got {steps_left}")
    result = planner.plan(initial_belief(scenario, args.seed), steps_left, scenario.problem)
    record = {
        "scenario": scenario.name,
        "planner": args.planner,
        "steps_left": steps_left,
        "control": result.control.tolist(),
        "sequence": result.sequence.tolist(),
        "sequence_indices": None if result.sequence_indices is None else list(result.sequence_indices),
        "objective": result.objective,
        "nodes": result.nodes,
        "seconds": result.seconds,
        **result.details,
    }
    if args.json:
        print(_json(record))
        return 0
    whole = " (the scenario's whole run; set --steps-left N)" if given is None else ""
    print(f"planner {args.planner} on {scenario.name}, {_steps(steps_left)} left{whole}")
    print(f"control now          {record['control']}")
    if result.sequence_indices is None:
        print(f"planned controls     {record['sequence']}")
    else:
        print(f"planned indices      {record['sequence_indices']}")
    objective = "not predicted" if result.objective is None else f"{result.objective:.6g}"
    print(f"predicted objective  {objective}")
    for key, value in result.details.items():
        print(f"{key.replace('_', ' '):<20} {value:.6g}")
    print(f"nodes evaluated      {result.nodes} in {result.seconds:.3g} s")
    return 0


def command_nees(args: argparse.Namespace, registry: Registry) -> int:
    """Monte Carlo NEES of the robot pose: is the filter consistent on this scenario?"""
    from .consistency import nees_study

    _check_seeds(args, args.runs)
    scenario = _scenario(args, registry)
    planner = _planner(args, registry)
    summary = nees_study(
        scenario, planner, runs=args.runs, steps=args.steps, seed=args.seed, progress=_progress_wanted(args)
    )
    low, high = summary.interval
    if args.json:
        print(
            _json(
                {
                    "scenario": scenario.name,
                    "planner": args.planner,
                    "runs": summary.runs,
                    "steps": summary.steps,
                    "seed": args.seed,
                    "time_average": summary.time_average,
                    "interval95": [low, high],
                    "fraction_inside": summary.fraction_inside,
                    "average": summary.average.tolist(),
                }
            )
        )
        return 0
    print(
        f"robot-pose NEES on {scenario.name}, planner {args.planner}: {summary.runs} runs "
        f"of {summary.steps} steps (seeds {args.seed}…{args.seed + summary.runs - 1})"
    )
    print(
        f"95 % interval of the run-average NEES   [{low:.3f}, {high:.3f}]  "
        "(a consistent filter averages 3, the pose's dimension)"
    )
    print(f"run-average NEES averaged over steps    {summary.time_average:.3f}")
    print(f"steps whose run-average is inside       {100 * summary.fraction_inside:.1f} %")
    marks = sorted({1, *range(0, summary.steps + 1, max(summary.steps // 5, 1))} - {0})
    print("at step  " + "  ".join(f"{k:>7d}" for k in marks))
    print("NEES     " + "  ".join(f"{summary.average[k]:7.3f}" for k in marks))
    return 0


def command_info_example(args: argparse.Namespace, registry: Registry) -> int:
    """The §III.A worked example: bounds on the smallest eigenvalue of the information."""
    from .analysis import PAPER_EXAMPLE, PAPER_REPORTED, worked_example

    sensor = load_scenario(INFO_EXAMPLE_SCENARIO, registry=registry).sensor
    if not np.allclose(np.diag(sensor.noise_cov), PAPER_EXAMPLE["observation_cov"]):
        raise ConfigurationError(f"scenario {INFO_EXAMPLE_SCENARIO!r}: its sensor's R is not the example's")
    result = worked_example(sensor)
    if args.json:
        print(_json({**result, "paper": PAPER_REPORTED, "example": PAPER_EXAMPLE}))
        return 0
    print("§III.A: one beacon at (0, 0), I0 = diag[100, 100, 100, 1, 1], R = diag[0.2, 0.1]")
    print(
        f"stationary at (5, 5), observing forever:   λ_min → {result['stationary']:.4f}"
        f"   (paper {PAPER_REPORTED['stationary']})"
    )
    for q, value in result["moved"].items():
        print(
            f"then at (7, 0), process noise {q:>3} per pose variable: λ_min → {value:.4f}"
            f"   (paper {PAPER_REPORTED['moved'][q]})"
        )
    return 0


INFO_EXAMPLE_SCENARIO = "info-example"
"""The built-in scenario whose sensor the §III.A example uses."""


@contextmanager
def _executor(args: argparse.Namespace) -> Iterator[tuple[Executor | None, int | None]]:
    """The executor of ``--workers`` / ``--dask``: ``(None, workers)`` for the local pool."""
    if args.workers is not None and args.workers < 1:
        raise ConfigurationError(f"--workers must be at least 1, got {args.workers}")
    if args.in_process and (args.workers is not None or args.dask is not None):
        raise ConfigurationError("--in-process runs in this process: give neither --workers nor --dask")
    if args.dask is None:
        yield None, args.workers
        return
    from .executors import dask_executor

    flags = f"--dask {args.dask}" + ("" if args.workers is None else f" --workers {args.workers}")
    with ExitStack() as stack:
        try:  # the cluster's errors name dask_executor's parameters; the user gave these flags
            executor = stack.enter_context(dask_executor(args.dask, workers=args.workers))
        except ConfigurationError as exc:
            raise ConfigurationError(f"{flags}: {exc}") from None
        yield executor, None


def _run_timeout(args: argparse.Namespace) -> float | None:
    """``--run-timeout``, checked (``None`` when not given)."""
    if args.run_timeout is None:
        return None
    return real_number("--run-timeout", args.run_timeout, strictly_positive=True)


class Interrupted(KeyboardInterrupt):
    """SIGTERM, raised in the driver as SIGINT raises :class:`KeyboardInterrupt`."""

    def __init__(self, signum: int) -> None:
        super().__init__(signal.Signals(signum).name)
        self.signum = signum


@contextmanager
def _interruptible() -> Iterator[None]:
    """While a study runs, SIGTERM interrupts it as SIGINT does: the workers are ended,
    the store keeps every finished run (in the main thread only, where signals arrive)."""

    def interrupt(signum: int, frame: object) -> None:
        raise Interrupted(signum)

    if threading.current_thread() is not threading.main_thread():
        yield
        return
    previous = signal.signal(signal.SIGTERM, interrupt)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, previous)


def _interrupted(args: argparse.Namespace, stored: str, exc: KeyboardInterrupt) -> int:
    """The one-line note of an interrupted study, and its exit code: 128 + the signal's
    number (130 for SIGINT, 143 for SIGTERM), as a shell reports a process the signal ended."""
    signum = exc.signum if isinstance(exc, Interrupted) else signal.SIGINT
    return _failed(args, f"interrupted ({signal.Signals(signum).name}); {stored}", 128 + signum)


def _failed(args: argparse.Namespace, message: str, code: int) -> int:
    """Say on stderr why the command ends, in one line (one JSON object under ``--json``),
    and return its exit code."""
    if getattr(args, "json", False):
        print(_json({"error": message, "command": args.command, "exit_code": code}), file=sys.stderr)
    else:
        print(f"activeslam {args.command}: {_one_line(message)}", file=sys.stderr)
    return code


def _open_store(path: str) -> Any:
    from .store import ResultStore

    return ResultStore(path)


def command_table1(args: argparse.Namespace, registry: Registry) -> int:
    """Table I with Fig. 1: the built-in ``table1`` sweep (or ``--sweep``), then its table
    and figures."""
    from . import experiments

    try:
        steps = None if args.steps is None else [int(s) for s in args.steps.split(",")]
    except ValueError:
        raise ConfigurationError(
            f"--steps must be a comma-separated list of integers, got {args.steps!r}"
        ) from None
    # bad input fails before a store is made
    experiments.table1_sweep(args.seeds, steps, sweep=args.sweep, registry=registry)
    if args.out:
        _check_writable("--out", Path(args.out), files=TABLE1_FILES)
    timeout = _run_timeout(args)
    store = _open_store(args.db) if args.db else None
    try:
        with _interruptible(), _executor(args) as (executor, workers):
            table = experiments.table1(
                seeds=args.seeds,
                steps=steps,
                sweep=args.sweep,
                executor=executor,
                workers=workers,
                progress=_progress_wanted(args),
                store=store,
                registry=registry,
                timeout=timeout,
                in_process=args.in_process,
            )
    except KeyboardInterrupt as exc:
        kept = (
            f"{len(store)} runs are stored in {args.db}; run the same command again to resume"
            if store is not None
            else "the runs were kept in memory only (give --db FILE to keep and resume them)"
        )
        return _interrupted(args, kept, exc)
    finally:
        if store is not None:
            store.close()
    text = experiments.format_table1(table)
    print(_json(table.to_dict()) if args.json else text, flush=True)  # shown even if --out fails
    if args.out:
        with _writing("--out", Path(args.out)):
            _write_table1_outputs(table, text, Path(args.out))
        if not args.json:
            print(f"table, figures and JSON written to {args.out}")
    return 0


TABLE1_FILES = ("table1.txt", "table1.json", "fig1.png", "trace.png")
"""What ``table1 --out DIR`` writes in DIR."""
REPORT_FILES = ("report.txt", "report.json", "distribution.png", "trace.png", "coverage.png")
"""What ``report --out DIR`` writes in DIR (``coverage.png`` only for runs stored with their
landmarks mapped per step)."""


def _write_table1_outputs(table: Any, text: str, out: Path) -> None:
    from . import experiments
    from .plot import save_figure, table1_paths_figure, trace_band_figure

    out.mkdir(parents=True, exist_ok=True)
    (out / "table1.txt").write_text(text + "\n", encoding="utf-8")
    (out / "table1.json").write_text(_json(table.to_dict(), indent=2), encoding="utf-8")
    steps = [cell.steps for cell in table.cells]
    shortest, longest = min(steps), max(steps)
    runs = {
        key: experiments.full_run(spec) for key, spec in experiments.figure_specs(table, shortest).items()
    }
    save_figure(table1_paths_figure(runs, table.sim_names), out / "fig1.png")
    curves: dict[str, dict[str, Any]] = {}
    for (scenario, sim), history in experiments.trace_histories(table, longest).items():
        curves.setdefault(scenario, {})[table.sim_names[sim]] = history
    save_figure(trace_band_figure(curves), out / "trace.png")


def command_sweep(args: argparse.Namespace, registry: Registry) -> int:
    """Run a sweep into a results store: only the runs the store lacks."""
    from .executors import run_sweep
    from .sweepfile import load_sweep

    if args.db == ":memory:":
        raise ConfigurationError("--db :memory: would keep no result; give a file (created if new)")
    sweep = load_sweep(args.sweep, registry=registry)  # a bad file fails before the store is touched
    timeout = _run_timeout(args)
    with _interruptible(), _executor(args) as (executor, workers), _open_store(args.db) as store:
        try:
            result = run_sweep(
                sweep,
                store,
                executor=executor,
                workers=workers,
                progress=_progress_wanted(args),
                retry_failed=args.retry_failed,
                timeout=timeout,
                in_process=args.in_process,
            )
        except KeyboardInterrupt as exc:
            kept = f"{len(store)} runs are stored in {args.db}; run the same command again to resume"
            return _interrupted(args, kept, exc)
    if args.json:
        print(_json({**result.to_dict(), "source": sweep.source, "db": args.db}))
        return 0
    merged = f" ({sweep.duplicates} listed twice, run once)" if sweep.duplicates else ""
    print(f"sweep {sweep.name} ({sweep.source}): {result.runs} runs{merged}")
    print(
        f"{result.already_stored} already stored, {result.ran} ran ({result.failed} failed) "
        f"in {result.seconds:.1f} s"
    )
    for owner, count in result.taken_over.items():
        print(f"{count} of them claimed by {owner}, a sweep that died: taken over")
    note = f", {result.failed_in_store} of them failed" if result.failed_in_store else ""
    if result.left_to_others:
        others = ", ".join(f"{count} by {owner}" for owner, count in result.left_to_others.items())
        print(
            f"store {args.db}: {result.runs - sum(result.left_to_others.values())} of the {result.runs} "
            f"runs stored{note}; the others are being run by another sweep on this store ({others})"
        )
        return 0
    print(
        f"store {args.db}: all {result.runs} runs of the sweep stored{note}; see: activeslam report {args.db}"
    )
    return 0


def command_report(args: argparse.Namespace, registry: Registry) -> int:
    """Statistics of a results store, and with ``--out`` its figures."""
    from .report import Report, format_report, report_figures
    from .runs import OWN_METRIC
    from .store import ResultStore

    if args.out:
        _check_writable("--out", Path(args.out), files=REPORT_FILES)
    with ResultStore(args.db, read_only=True) as store:
        defaults = store.report_defaults()
        outcomes = store.outcomes()
    metric = args.metric or defaults.get("metric") or OWN_METRIC
    baseline = args.baseline or defaults.get("baseline")
    report = Report.of(outcomes, metric=metric, baseline=baseline)
    text = format_report(report, title=args.db)
    if args.out:
        from .plot import save_figure

        out = Path(args.out)
        with _writing("--out", out):
            out.mkdir(parents=True, exist_ok=True)
            (out / "report.txt").write_text(text + "\n", encoding="utf-8")
            (out / "report.json").write_text(_json(report.to_dict(), indent=2), encoding="utf-8")
            figures = report_figures(report)
            for name, figure in figures.items():
                save_figure(figure, out / name)
    if args.json:
        print(_json(report.to_dict()))
        return 0
    print(text)
    if args.out:
        written = ["report.txt", "report.json", *figures]
        print(f"\n{', '.join(written[:-1])} and {written[-1]} written to {args.out}")
    return 0


def _add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """--workers, --dask, --in-process and --run-timeout, shared by the commands that run studies."""
    parser.add_argument("--workers", type=int, default=None, help="worker processes (default: CPU count)")
    parser.add_argument(
        "--dask",
        metavar="ADDRESS",
        default=None,
        help="run on a Dask cluster: a scheduler address (tcp://host:8786), or 'local' for a "
        "LocalCluster of --workers processes on this machine",
    )
    parser.add_argument(
        "--in-process",
        action="store_true",
        help="run every run in this process, one after another, for debugging (e.g. under pdb); "
        "a run that exits or crashes ends the command",
    )
    parser.add_argument(
        "--run-timeout",
        type=float,
        default=None,
        metavar="SECONDS",
        help="seconds one run may take, from its own start; a run over it is stored as failed "
        "(RunTimeout) and its worker replaced (default: the sweep file's timeout, else no limit)",
    )


def _world_lines(run: Run) -> list[str]:
    """``simulate``'s lines on the whole-world metrics, and a warning when the final landmark
    NEES lies outside its two-sided 99 % χ² interval."""
    to_90 = (
        "never 90 % mapped"
        if run.steps_to_90 is None
        else f"90 % mapped at step {run.steps_to_90}, {run.distance_to_90:.4g} m travelled"
    )
    robot = float(np.trace(run.final_belief.robot_cov))
    landmarks = run.final_world_uncertainty - robot
    lines = [
        f"mapped              {run.mapped} of {run.num_landmarks} landmarks; {to_90}",
        f"world uncertainty   {run.final_world_uncertainty:.6g} m²  (trace(P): robot {robot:.4g} + "
        f"landmarks {landmarks:.6g}; unmapped at 2·({run.prior_std:g} m)²)",
        f"world error         {run.world_error:.6g} m²  (landmarks against the truth; "
        f"{landmarks:.6g} expected if consistent)",
        f"map RMSE            {_metre(run.map_rmse)}  (mapped landmarks, at the end)",
        f"robot RMSE          {_metre(run.robot_rmse)}  (position, over every step)",
        f"path length         {_metre(run.path_length)}",
    ]
    dof, nees = run.landmark_nees_dof, run.landmark_nees
    if not math.isfinite(nees):
        lines.append("landmark NEES       —  (no landmark mapped)")
        return lines
    lines.append(
        f"landmark NEES       {nees:.4g} with {dof} dof  (NEES/dof {nees / dof:.3g}; 1 if consistent)"
    )
    low, high = nees_interval(dof)
    if not low <= nees <= high:
        side = "overconfident (errors larger than P says)" if nees > high else "too cautious"
        lines.append(
            f"warning: landmark NEES {nees:.4g} outside its 99 % χ² interval [{low:.4g}, {high:.4g}] "
            f"({dof} dof): the map is {side}"
        )
    return lines


def _metre(value: float) -> str:
    return f"{value:.4g} m" if math.isfinite(value) else "—"


def _pose_error(run: Any) -> str:
    error = run.est_poses[-1] - run.true_poses[-1]
    return f"dx {error[0]:+.3g} m, dy {error[1]:+.3g} m, dφ {error[2]:+.3g} rad"


def _add_run_arguments(parser: argparse.ArgumentParser) -> None:
    """SCENARIO, --planner, -o and --objective, shared by the commands that run a planner."""
    parser.add_argument(
        "scenario",
        metavar="SCENARIO",
        help=f"a scenario TOML file or a built-in name ({', '.join(builtin_scenarios())})",
    )
    parser.add_argument("--planner", required=True, help="planner name (see 'activeslam plugins')")
    parser.add_argument(
        "-o",
        "--option",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="planner option, value read as TOML (repeatable)",
    )
    parser.add_argument(
        "--objective",
        default=None,
        help="what the planner minimises, an objective's name (default: trace; see 'activeslam plugins')",
    )
    parser.add_argument(
        "--filter-update",
        default=None,
        metavar="UPDATE",
        help="the filter's measurement update: standard (the EKF's), iterated or invariant (consistent "
        "on long runs; see docs/consistency.md); default: the scenario's [filter] update",
    )


JSON_HELP = (
    "--json prints strict JSON on stdout: a non-finite number (NaN, or the -Infinity "
    "log-det of a singular covariance) is null. Under --json an error is one line of JSON "
    'on stderr, {"error": ..., "command": ..., "exit_code": 2}.'
)
"""What every command's ``--json`` promises, in ``activeslam --help``."""


def build_parser() -> argparse.ArgumentParser:
    """The argument parser of the ``activeslam`` command."""
    parser = argparse.ArgumentParser(
        prog="activeslam",
        description="Active EKF-SLAM: simulate and plan robot trajectories.",
        epilog=JSON_HELP,
    )
    parser.add_argument("--version", action="version", version=f"%(prog)s {__version__}")
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    plugins = commands.add_parser("plugins", help="list planners, models and objectives")
    plugins.add_argument("--json", action="store_true", help="print JSON")
    plugins.set_defaults(handler=command_plugins)

    sim = commands.add_parser("simulate", help="run one closed-loop simulation")
    _add_run_arguments(sim)
    sim.add_argument("--steps", type=int, default=None, help="steps (default: the scenario's)")
    sim.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    sim.add_argument("--json", action="store_true", help="print the run as JSON")
    sim.add_argument("--plot", metavar="FILE.png", help="draw paths and 95%% ellipses to FILE")
    sim.add_argument(
        "--trajectory",
        metavar="DIR",
        help="write the estimated and true paths (TUM, as evo reads them) and the landmarks (CSV) to DIR",
    )
    sim.add_argument(
        "--regret-horizon",
        type=int,
        default=None,
        metavar="N",
        help="record at each decision greedy's regret against the exhaustive N-step optimum",
    )
    sim.set_defaults(handler=command_simulate)

    anim = commands.add_parser("animate", help="run one closed-loop simulation and write it as an animation")
    _add_run_arguments(anim)
    anim.add_argument("--steps", type=int, default=None, help="steps (default: the scenario's)")
    anim.add_argument("--seed", type=int, default=0, help="random seed (default 0)")
    anim.add_argument(
        "--out",
        required=True,
        metavar="FILE.gif",
        help="the animation: .gif, or .mp4 when ffmpeg is installed",
    )
    anim.add_argument("--fps", type=int, default=8, help="frames per second (default 8)")
    anim.add_argument(
        "--dpi", type=float, default=80.0, help="dots per inch of the 8.6 x 5.6 in frames (default 80)"
    )
    anim.add_argument(
        "--every", type=int, default=1, help="draw every N-th step, and the last (default 1: every step)"
    )
    anim.add_argument("--json", action="store_true", help="print the run as JSON")
    anim.set_defaults(handler=command_animate)

    plan = commands.add_parser("plan", help="one planning decision from a scenario's initial belief")
    _add_run_arguments(plan)
    plan.add_argument(
        "--steps-left", type=int, default=None, help="steps left N (default: the scenario's steps)"
    )
    plan.add_argument("--horizon", type=int, default=None, help="deprecated alias of --steps-left")
    plan.add_argument("--seed", type=int, default=0, help="seed of the first observation (default 0)")
    plan.add_argument("--json", action="store_true", help="print the decision as JSON")
    plan.set_defaults(handler=command_plan)

    info = commands.add_parser("info-example", help="the §III.A information-matrix example")
    info.add_argument("--json", action="store_true", help="print JSON")
    info.set_defaults(handler=command_info_example)

    table = commands.add_parser("table1", help="reproduce Table I and Fig. 1 of the paper")
    table.add_argument(
        "--sweep",
        default="table1",
        help="the Table I sweep, a built-in name or a sweep file (default table1; table1-all-cells: "
        "the regime where every cell of the paper's table appears)",
    )
    table.add_argument("--seeds", type=int, default=None, help="seeds per cell (default: the sweep's, 20)")
    table.add_argument(
        "--steps", default=None, help="run lengths, comma-separated (default: the sweep's, 50,500)"
    )
    _add_executor_arguments(table)
    table.add_argument("--db", metavar="FILE.sqlite", help="keep the runs in this results store (and resume)")
    table.add_argument("--out", metavar="DIR", help="write table1.txt, table1.json, fig1.png, trace.png")
    table.add_argument("--json", action="store_true", help="print JSON")
    table.set_defaults(handler=command_table1)

    sweep = commands.add_parser("sweep", help="run a sweep into a results store, resuming where it stopped")
    sweep.add_argument("sweep", metavar="SWEEP", help="a sweep TOML file or a built-in name (table1)")
    sweep.add_argument(
        "--db", required=True, metavar="FILE.sqlite", help="the results store (created if new)"
    )
    _add_executor_arguments(sweep)
    sweep.add_argument("--retry-failed", action="store_true", help="run the runs stored as failed again")
    sweep.add_argument("--json", action="store_true", help="print JSON")
    sweep.set_defaults(handler=command_sweep)

    report = commands.add_parser("report", help="statistics and figures of a results store")
    report.add_argument("db", metavar="FILE.sqlite", help="a results store")
    report.add_argument(
        "--baseline", default=None, help="planner to compare with (default: the sweep's [report] baseline)"
    )
    report.add_argument(
        "--metric",
        default=None,
        help="'objective' (each run's own) or an objective name (default: the sweep's [report] metric)",
    )
    report.add_argument("--out", metavar="DIR", help="write report.txt, report.json and figures")
    report.add_argument("--json", action="store_true", help="print JSON")
    report.set_defaults(handler=command_report)

    nees = commands.add_parser("nees", help="Monte Carlo consistency (NEES) of the robot pose")
    _add_run_arguments(nees)
    nees.add_argument("--runs", type=int, default=50, help="Monte Carlo runs (default 50)")
    nees.add_argument("--steps", type=int, default=30, help="steps per run (default 30)")
    nees.add_argument("--seed", type=int, default=0, help="first seed (default 0)")
    nees.add_argument("--json", action="store_true", help="print JSON")
    nees.set_defaults(handler=command_nees)
    return parser


LINE_BREAKS = "\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029"
"""What :meth:`str.splitlines` splits at."""


def _one_line(message: str) -> str:
    """``message`` on one line: each line break in it (a key or name read from a file may
    hold one) written as its escape, ``\\n`` for a newline."""
    return "".join(repr(c)[1:-1] if c in LINE_BREAKS else c for c in message)


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for bad input, with a one-line message)."""
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return int(args.handler(args, default_registry()))
    except ActiveSlamError as exc:
        return _failed(args, str(exc) if getattr(args, "json", False) else f"error: {exc}", 2)
    except BrokenPipeError:  # the reader went away (``activeslam plugins | head``): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
