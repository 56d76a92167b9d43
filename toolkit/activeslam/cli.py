"""The ``activeslam`` command: tables and figures for people, ``--json`` for machines."""

from __future__ import annotations

import argparse
import json
import math
import os
import signal
import sys
import tempfile
import threading
import warnings
from collections.abc import Iterator, Sequence
from concurrent.futures import Executor
from contextlib import ExitStack, contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any, NoReturn

import numpy as np

from . import __version__
from ._compiled import kernels_in_use
from .errors import ActiveSlamError, ActiveSlamWarning, ConfigurationError
from .lookahead_value import RegretRecorder
from .metrics import nees_interval
from .observers import Observer, OnStep
from .options import ANIMATION_DPI, ANIMATION_FPS, Option, integer, parse_option
from .registry import Registry, default_registry
from .runs import planner_takes_objective
from .scenario import RUN_STEPS, Scenario, builtin_scenarios, load_scenario, with_filter_update
from .simulate import Run, simulate
from .sweepfile import MAX_SEED, RUN_TIMEOUT, SEED, SEED_COUNT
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
    """Fail before the work, not after it: ``option``'s ``target`` can be written, a file
    in a folder that exists or, given the ``files`` it gets, a folder (made, with its
    parents, where missing). Tried, not inferred from permissions: a file is made and
    removed in the folder that would hold the outputs (``/proc`` lets no one, root
    included, make one)."""
    if files:
        if target.exists() and not target.is_dir():
            raise ConfigurationError(f"{option} {target}: not a folder")
        outputs = [target / name for name in files]
        folder = next(p for p in [target, *target.parents] if p.exists())
        if not folder.is_dir():
            raise ConfigurationError(f"{option} {target}: {folder} is a file, not a folder")
    else:
        if target.is_dir():
            raise ConfigurationError(f"{option} {target}: a folder, not a file")
        outputs, folder = [target], target.parent
        if not folder.is_dir():
            what = "is a file, not a folder" if folder.exists() else "does not exist (make it first)"
            raise ConfigurationError(f"{option} {target}: the folder {folder} {what}")
    for output in outputs:
        if output.is_dir():
            raise ConfigurationError(f"{option} {target}: {output} is a folder, not a file")
        if output.exists():
            try:
                output.open("r+b").close()
            except OSError as exc:
                raise ConfigurationError(
                    f"{option} {target}: {output} cannot be written ({exc.strerror})"
                ) from None
    try:
        with tempfile.TemporaryFile(dir=folder):
            pass
    except OSError as exc:
        raise ConfigurationError(f"{option} {target}: cannot write in {folder} ({exc.strerror})") from None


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
    if args.record_measurements and not args.json:
        raise ConfigurationError("--record-measurements adds the measurements to --json; give --json too")
    if args.plot:
        from .plot import check_figure_path

        try:
            check_figure_path(args.plot)
        except ConfigurationError as exc:
            raise ConfigurationError(f"--plot {exc}") from None
        _check_writable("--plot", Path(args.plot))
    if args.trajectory:
        _check_writable("--trajectory", Path(args.trajectory), files=TRAJECTORY_FILES)
    observers: list[Observer] = []
    if args.regret_horizon is not None:
        observers.append(RegretRecorder(args.regret_horizon))
    scenario, run = _simulated(
        args, registry, observers=observers, record_measurements=args.record_measurements or None
    )
    if args.plot:
        from .plot import run_figure, save_figure

        with _writing("--plot", Path(args.plot)):
            figure = run_figure(run, sensor=scenario.sensor, bounds=_drawn_bounds(scenario))
            save_figure(figure, args.plot)
    if args.trajectory:
        with _writing("--trajectory", Path(args.trajectory)):
            run.write_tum(args.trajectory)
    if args.json:
        print(_json(run.to_dict(measurements=args.record_measurements)))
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
    if run.association != "known":
        counts = run.association_counts
        print(
            f"association         {run.association}: {counts['correct']} correct, {counts['wrong']} wrong, "
            f"{counts['new']} new, {counts['spurious']} spurious landmarks, {counts['dropped']} dropped"
        )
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


def _drawn_bounds(scenario: Scenario) -> Any:
    """The world's bounds a run's figure draws: the scenario's ``[world] bounds`` if it
    gives them (the default bounds are no wall, so not drawn)."""
    return scenario.bounds if "bounds" in scenario.document.get("world", {}) else None


def command_animate(args: argparse.Namespace, registry: Registry) -> int:
    """Run one closed-loop simulation and write it as an animation, one frame per step."""
    from .plot import animate, check_animation_settings

    try:  # all before the run
        check_animation_settings(args.out, fps=args.fps, dpi=args.dpi, every=args.every)
    except ConfigurationError as exc:
        raise ConfigurationError(f"--out {exc}") from None
    _check_writable("--out", Path(args.out))
    _check_seeds(args)
    beliefs: list[Any] = []
    scenario, run = _simulated(args, registry, observers=[OnStep(lambda k, belief: beliefs.append(belief))])
    with _writing("--out", Path(args.out)):  # a disk that fills while the frames are written
        frames = animate(
            run,
            beliefs,
            args.out,
            sensor=scenario.sensor,
            bounds=_drawn_bounds(scenario),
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
        if args.steps_left is not None:
            raise ConfigurationError("give --steps-left only (--horizon is its deprecated alias)")
        warnings.warn(
            "--horizon is deprecated and will be removed in 0.3; "
            "it means --steps-left (a planner's N0 is -o horizon=N)",
            ActiveSlamWarning,
            stacklevel=1,
        )
    _check_seeds(args)
    scenario = _scenario(args, registry)
    planner = _planner(args, registry)
    given = args.steps_left if args.steps_left is not None else args.horizon
    steps_left = scenario.steps if given is None else given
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
    explained = getattr(planner, "details_doc", {})
    for key, value in result.details.items():
        why = f"  ({explained[key]})" if key in explained else ""
        print(f"{key.replace('_', ' '):<20} {_detail(value)}{why}")
    print(f"nodes evaluated      {result.nodes} in {result.seconds:.3g} s")
    return 0


def _detail(value: Any) -> str:
    """An entry of a decision's ``details`` for people: yes or no, a number, or as JSON."""
    if isinstance(value, bool | np.bool_):
        return "yes" if value else "no"
    if isinstance(value, int | float | np.integer | np.floating):
        return f"{value:.6g}"
    return _json(value)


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
    """Say on stderr why the command ends, in one line (one JSON object under ``--json``,
    with the warnings it kept), and return its exit code."""
    if getattr(args, "json", False):
        record = {"error": message, "command": args.command, "exit_code": code}
        kept = getattr(args, "warnings", [])
        print(_json(record | ({"warnings": kept} if kept else {})), file=sys.stderr)
    else:
        prefix = "activeslam" if args.command is None else f"activeslam {args.command}"
        print(f"{prefix}: {_one_line(message)}", file=sys.stderr)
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
    timeout = args.run_timeout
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
    if not args.json:
        print(text, flush=True)  # shown even if --out fails
    if args.out:
        with _writing("--out", Path(args.out)):
            _write_table1_outputs(table, text, Path(args.out))
    if args.json:  # printed once the outputs are written: a failure leaves stdout empty
        print(_json(table.to_dict()))
    elif args.out:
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
    timeout = args.run_timeout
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
        return _runs_failed(args, result.failed_in_store, result.runs)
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
        return _runs_failed(args, result.failed_in_store, result.runs)
    print(
        f"store {args.db}: all {result.runs} runs of the sweep stored{note}; see: activeslam report {args.db}"
    )
    return _runs_failed(args, result.failed_in_store, result.runs)


RUNS_FAILED = 1
"""The exit code of a sweep that stored every run it could but some of them as failed (2 is
bad input, refused before any run)."""


def _runs_failed(args: argparse.Namespace, failed: int, runs: int) -> int:
    """The exit code of a finished sweep: 0, or :data:`RUNS_FAILED` with one line saying
    how many of its runs the store holds as failed."""
    if not failed:
        return 0
    message = (
        f"{failed} of the sweep's {runs} runs are stored as failed; see activeslam report {args.db} "
        "(its failed runs with their errors), --retry-failed runs them again"
    )
    return _failed(args, message, RUNS_FAILED)


def command_report(args: argparse.Namespace, registry: Registry) -> int:
    """Statistics of a results store, and with ``--out`` its figures."""
    from .report import Report, format_report, report_figures
    from .store import ResultStore
    from .sweepfile import recorded_labels

    if args.out:
        _check_writable("--out", Path(args.out), files=REPORT_FILES)
    with ResultStore(args.db, read_only=True) as store:
        defaults = store.report_defaults()
        labels = recorded_labels(store.sweep_documents())
        outcomes = store.outcomes()
    metric = args.metric or defaults.get("metric")
    baseline = args.baseline or defaults.get("baseline")
    report = Report.of(outcomes, metric=metric, baseline=baseline, labels=labels)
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


WORKERS = Option("integer", None, "Worker processes.", minimum=1, maximum=4096, name="workers")
"""``--workers``: at least one process, and no more than a machine runs."""


@dataclass(frozen=True)
class BoundedFlag:
    """How argparse reads a numeric flag: its text as the number ``option`` declares,
    checked by it (one declaration bounds the flag and the field of a file it stands for)."""

    flag: str
    option: Option

    def __call__(self, text: str) -> Any:
        whole = self.option.kind == "integer"
        try:
            value = int(text) if whole else float(text)
        except ValueError:
            raise argparse.ArgumentTypeError(
                f"must be {'an integer' if whole else 'a number'}, got {text!r}"
            ) from None
        try:
            return self.option.check(value, self.flag)
        except ConfigurationError as exc:
            raise argparse.ArgumentTypeError(str(exc).removeprefix(f"{self.flag} ")) from None


def _add_bounded(
    parser: argparse.ArgumentParser, flag: str, option: Option, default: Any, help: str, **more: Any
) -> None:
    """Add the numeric ``flag``, read and bounded by ``option`` (its bounds close the help)."""
    parser.add_argument(
        flag, type=BoundedFlag(flag, option), default=default, help=f"{help}; {option.describe()}", **more
    )


def _add_executor_arguments(parser: argparse.ArgumentParser) -> None:
    """--workers, --dask, --in-process and --run-timeout, shared by the commands that run studies."""
    _add_bounded(parser, "--workers", WORKERS, None, "worker processes (default: CPU count)")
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
    _add_bounded(
        parser,
        "--run-timeout",
        RUN_TIMEOUT,
        None,
        "seconds one run may take, from its own start; a run over it is stored as failed "
        "(RunTimeout) and its worker replaced (default: the sweep file's timeout, else no limit)",
        metavar="SECONDS",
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


def build_parser() -> Parser:
    """The argument parser of the ``activeslam`` command."""
    parser = Parser(
        prog="activeslam",
        description="Active EKF-SLAM: simulate and plan robot trajectories.",
        epilog=JSON_HELP,
    )
    parser.add_argument("--version", action=_VersionAction)
    commands = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    plugins = commands.add_parser("plugins", help="list planners, models and objectives")
    plugins.add_argument("--json", action="store_true", help="print JSON")
    plugins.set_defaults(handler=command_plugins)

    sim = commands.add_parser("simulate", help="run one closed-loop simulation")
    _add_run_arguments(sim)
    _add_bounded(sim, "--steps", RUN_STEPS, None, "steps (default: the scenario's)")
    _add_bounded(sim, "--seed", SEED, 0, "random seed (default 0)")
    sim.add_argument("--json", action="store_true", help="print the run as JSON")
    sim.add_argument(
        "--record-measurements",
        action="store_true",
        help="with --json: every step's measurements as the filter received them (range, bearing), "
        "their sources and the filter's decision for each (landmark id, new or dropped)",
    )
    sim.add_argument("--plot", metavar="FILE.png", help="draw paths and 95%% ellipses to FILE")
    sim.add_argument(
        "--trajectory",
        metavar="DIR",
        help="write the estimated and true paths (TUM, as evo reads them) and the landmarks (CSV) to DIR",
    )
    _add_bounded(
        sim,
        "--regret-horizon",
        RUN_STEPS,
        None,
        "record at each decision greedy's regret against the exhaustive N-step optimum",
        metavar="N",
    )
    sim.set_defaults(handler=command_simulate)

    anim = commands.add_parser("animate", help="run one closed-loop simulation and write it as an animation")
    _add_run_arguments(anim)
    _add_bounded(anim, "--steps", RUN_STEPS, None, "steps (default: the scenario's)")
    _add_bounded(anim, "--seed", SEED, 0, "random seed (default 0)")
    anim.add_argument(
        "--out",
        required=True,
        metavar="FILE.gif",
        help="the animation: .gif, or .mp4 when ffmpeg is installed",
    )
    _add_bounded(anim, "--fps", ANIMATION_FPS, 8, "frames per second (default 8)")
    _add_bounded(anim, "--dpi", ANIMATION_DPI, 80.0, "dots per inch of the 8.6 x 5.6 in frames (default 80)")
    _add_bounded(anim, "--every", RUN_STEPS, 1, "draw every N-th step, and the last (default 1: every step)")
    anim.add_argument("--json", action="store_true", help="print the run as JSON")
    anim.set_defaults(handler=command_animate)

    plan = commands.add_parser("plan", help="one planning decision from a scenario's initial belief")
    _add_run_arguments(plan)
    _add_bounded(plan, "--steps-left", RUN_STEPS, None, "steps left N (default: the scenario's steps)")
    _add_bounded(plan, "--horizon", RUN_STEPS, None, "deprecated alias of --steps-left")
    _add_bounded(plan, "--seed", SEED, 0, "seed of the first observation (default 0)")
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
    _add_bounded(table, "--seeds", SEED_COUNT, None, "seeds per cell (default: the sweep's, 20)")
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
        "--baseline",
        default=None,
        help="planner to compare with: its sweep file's label, its name with options as the tables "
        "show it, or its name (default: the sweep's [report] baseline)",
    )
    report.add_argument(
        "--metric",
        default=None,
        help="'objective' (each run's own), an objective name or a whole-world metric (default: the "
        "sweep's [report] metric, else each run's own objective, or where some runs left landmarks "
        "unmapped world_error, else world_uncertainty)",
    )
    report.add_argument("--out", metavar="DIR", help="write report.txt, report.json and figures")
    report.add_argument("--json", action="store_true", help="print JSON")
    report.set_defaults(handler=command_report)

    nees = commands.add_parser("nees", help="Monte Carlo consistency (NEES) of the robot pose")
    _add_run_arguments(nees)
    _add_bounded(nees, "--runs", SEED_COUNT, 50, "Monte Carlo runs (default 50)")
    _add_bounded(nees, "--steps", RUN_STEPS, 30, "steps per run (default 30)")
    _add_bounded(nees, "--seed", SEED, 0, "first seed (default 0)")
    nees.add_argument("--json", action="store_true", help="print JSON")
    nees.set_defaults(handler=command_nees)
    parser.commands = tuple(commands.choices)
    return parser


LINE_BREAKS = "\n\r\v\f\x1c\x1d\x1e\x85\u2028\u2029"
"""What :meth:`str.splitlines` splits at."""


def _one_line(message: str) -> str:
    """``message`` on one line: each line break in it (a key or name read from a file may
    hold one) written as its escape, ``\\n`` for a newline."""
    return "".join(repr(c)[1:-1] if c in LINE_BREAKS else c for c in message)


class UsageError(ConfigurationError):
    """The command line itself is wrong (a flag's value, a missing argument): argparse's
    message, shown as every other error is."""


class Parser(argparse.ArgumentParser):
    """argparse's parser, its errors raised (:class:`UsageError`) rather than printed with
    the usage, so that :func:`main` says them in its one line (one JSON object under
    ``--json``)."""

    commands: tuple[str, ...] = ()
    """The commands (``build_parser`` sets them on the top parser)."""

    def error(self, message: str) -> NoReturn:
        """Raise ``message`` as a :class:`UsageError` (argparse would print it and exit)."""
        raise UsageError(message)


class _VersionAction(argparse.Action):
    """``--version``: the version and which kernels the look-ahead engine loads."""

    def __init__(self, option_strings: Sequence[str], dest: str, **kwargs: Any) -> None:
        super().__init__(option_strings, dest, nargs=0, help="print the version and the kernels in use")

    def __call__(self, parser: argparse.ArgumentParser, *args: Any, **kwargs: Any) -> NoReturn:
        print(f"activeslam {__version__}\nkernels: {kernels_in_use()}")
        parser.exit()


def _context(parser: Parser, argv: Sequence[str]) -> argparse.Namespace:
    """What an error before the arguments are parsed is said with: the command named in
    ``argv`` (``None`` if none is) and whether ``--json`` (or an abbreviation) was given."""
    command = next((a for a in argv if a in parser.commands), None)
    as_json = any(a.startswith("--j") and "--json".startswith(a) for a in argv)
    return argparse.Namespace(command=command, json=as_json, warnings=[])


@contextmanager
def _warnings_kept(args: argparse.Namespace) -> Iterator[None]:
    """While the command runs, every warning (numpy's, scipy's, activeslam's own) is one
    line: on stderr as it happens, or under ``--json`` kept in ``args.warnings`` for the
    one JSON line that ends the command."""

    def show(message: Warning | str, category: type[Warning], *rest: Any, **more: Any) -> None:
        text = _one_line(f"{message}" if category is ActiveSlamWarning else f"{category.__name__}: {message}")
        if args.json:
            args.warnings.append(text)
        else:
            print(f"activeslam {args.command}: warning: {text}", file=sys.stderr, flush=True)

    with warnings.catch_warnings():
        warnings.simplefilter("always", ActiveSlamWarning)
        warnings.showwarning = show
        yield


def main(argv: Sequence[str] | None = None) -> int:
    """Entry point; returns the exit status (2 for bad input, with a one-line message; 1 for a
    sweep that stored failed runs)."""
    argv = sys.argv[1:] if argv is None else list(argv)
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except UsageError as exc:
        context = _context(parser, argv)
        usage = "activeslam" if context.command is None else f"activeslam {context.command}"
        message = f"{exc} (see: {usage} --help)"
        return _failed(context, message if context.json else f"error: {message}", 2)
    args.warnings = []
    try:
        with _warnings_kept(args):
            code = int(args.handler(args, default_registry()))
    except ActiveSlamError as exc:
        return _failed(args, str(exc) if args.json else f"error: {exc}", 2)
    except KeyboardInterrupt as exc:  # a study says what it kept; any other command, this
        return _interrupted(args, "the command did not finish", exc)
    except BrokenPipeError:  # the reader went away (``activeslam plugins | head``): not an error
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0
    if args.json and args.warnings and code == 0:
        print(_json({"warnings": args.warnings, "command": args.command}), file=sys.stderr)
    return code
