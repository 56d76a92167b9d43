"""Where studies spend their time: the closed loop's step, side by side with a lean loop and
with an earlier checkout.

    python benchmarks/closed_loop.py [--baseline PYTHON] [--json FILE] [--quick] [--no-studies]
    python benchmarks/closed_loop.py --markdown FILE     # the tables of docs/performance.md

Three measurements, ratios beside the times:

1. **Time per step** of ``circular``, ``greedy`` and ``hybrid`` (N0 = 3) on ``paper-3``,
   ``paper-7``, ``world-35`` and ``grid-100``: ``simulate`` of this checkout, ``simulate``
   of the ``--baseline`` checkout (its own interpreter, run as a child process on the same
   cases), and a lean numpy EKF-SLAM loop written below (the same model objects, no
   checks, a Python loop over the visible landmarks; greedy as a one-step search over
   ``U`` with the same loop), taking turns in one run. Each side runs in a fresh child
   process: one short run to warm up, then ``--repeats`` runs of ``--steps`` steps, the
   median time per step reported (the child's CPU time, which a loaded machine disturbs
   less than the wall clock). The lean loop has no counterpart of ``hybrid``'s
   three-step search and is left out there.
2. **Wall time of the studies as a user runs them**: ``activeslam table1 --seeds 20`` and
   ``activeslam sweep exploration --workers 2`` with each checkout's command, alternating
   (``--no-studies`` skips them: several minutes).
3. **Peak memory** (the child's peak resident set) of a ``grid-100`` ``lawnmower`` run of
   1500 steps against one of 400, for each checkout.

BLAS is pinned to one thread in every child (as the study workers pin it), so that both
sides do the same arithmetic on a shared machine; the load average at the start and the
end is recorded. To keep edits made while it runs out of the measurement, run it from a
snapshot of the checkout with ``PYTHONPATH`` pointing at the snapshot's ``toolkit`` and
``plugins`` (the baseline's children do not see it).
"""

from __future__ import annotations

import os

for _variable in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_variable, "1")

import argparse
import json
import resource
import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

Array = np.ndarray

SCENARIOS = ("paper-3", "paper-7", "world-35", "grid-100")
PLANNERS = {"circular": {}, "greedy": {}, "hybrid": {"horizon": 3}}
LEAN_PLANNERS = ("circular", "greedy")
MEMORY_STEPS = (400, 1500)
HERE = Path(__file__).resolve()
DEFAULT_JSON = HERE.parent.parent / "docs" / "benchmarks" / "closed-loop.json"


# --- the lean loop ---------------------------------------------------------------------------


class LeanSlam:
    """EKF-SLAM as a user writes it in an afternoon: numpy arrays, the scenario's model
    objects, landmarks corrected one at a time, no checks."""

    def __init__(self, scenario: Any, first: tuple[Array, Array]) -> None:
        self.motion, self.sensor = scenario.motion, scenario.sensor
        self.x = np.array(scenario.pose, dtype=float)
        self.P = np.diag(np.square(scenario.pose_std))
        self.slots: dict[int, int] = {}
        self.correct(*first)

    def predict(self, u: Array) -> tuple[Array, Array]:
        """The predicted ``(x, P)`` after ``u`` (the estimate is left as it is)."""
        f1, f2 = self.motion.jacobians(self.x[:3], u)
        x = self.x.copy()
        x[:3] = self.motion.step(self.x[:3], u)
        P = self.P.copy()
        P[:3, :] = f1 @ P[:3, :]
        P[:, :3] = P[:, :3] @ f1.T
        P[:3, :3] += f2 @ self.motion.noise_cov @ f2.T
        return x, P

    def corrected(self, x: Array, P: Array, i: int, z: Array) -> tuple[Array, Array]:
        """``(x, P)`` after the observation ``z`` of the known landmark ``i``."""
        s = 3 + 2 * self.slots[i]
        rows = [0, 1, 2, s, s + 1]
        h_robot, h_landmark = self.sensor.jacobians(x[:3], x[None, s : s + 2])
        H = np.hstack([h_robot[0], h_landmark[0]])
        PHt = P[:, rows] @ H.T
        K = PHt @ np.linalg.inv(H @ PHt[rows] + self.sensor.noise_cov)
        innovation = self.sensor.residual(z, self.sensor.observe(x[:3], x[None, s : s + 2])[0])
        return x + K @ innovation, P - K @ PHt.T

    def correct(self, z: Array, seen: Array) -> None:
        """The update with the observations ``z`` (``(m, 2)``) of the landmarks ``seen``."""
        for i in seen:
            if i in self.slots:
                self.x, self.P = self.corrected(self.x, self.P, int(i), z[i])
            else:
                self.add(int(i), z[i])

    def add(self, i: int, z: Array) -> None:
        """Landmark ``i`` joins the state from its first observation."""
        g_robot, g_z = (g[0] for g in self.sensor.inverse_jacobians(self.x[:3], z[None]))
        n = self.x.shape[0]
        P = np.empty((n + 2, n + 2))
        P[:n, :n] = self.P
        P[n:, :n] = g_robot @ self.P[:3, :]
        P[:n, n:] = P[n:, :n].T
        P[n:, n:] = g_robot @ self.P[:3, :3] @ g_robot.T + g_z @ self.sensor.noise_cov @ g_z.T
        self.x = np.concatenate([self.x, self.sensor.inverse(self.x[:3], z[None])[0]])
        self.P = P
        self.slots[i] = len(self.slots)

    def greedy(self, controls: Array) -> int:
        """The row of ``controls`` whose prediction, updated with zero innovation for the
        known landmarks visible from the predicted pose, has the least trace."""
        traces = []
        for u in controls:
            x, P = self.predict(u)
            known = np.array([x[3 + 2 * self.slots[i] : 5 + 2 * self.slots[i]] for i in self.slots])
            if known.size:
                for i, sees in zip(self.slots, self.sensor.visible(x[:3], known), strict=True):
                    if sees:
                        s = 3 + 2 * self.slots[i]
                        _, P = self.corrected(x, P, i, self.sensor.observe(x[:3], x[None, s : s + 2])[0])
            traces.append(np.trace(P))
        return int(np.argmin(traces))


def lean_run(scenario: Any, planner: str, steps: int, seed: int) -> None:
    """A run of the lean loop: ``circular`` drives row 0 of ``U``, ``greedy`` searches one step."""
    from activeslam.simulate import draw_noise

    motion, sensor, landmarks = scenario.motion, scenario.sensor, scenario.landmarks
    process, sensed = draw_noise(scenario, steps, seed)
    truth = scenario.pose.copy()

    def sense(k: int) -> tuple[Array, Array]:
        z = sensor.observe(truth, landmarks) + sensed[k]
        return z, np.flatnonzero(sensor.visible(truth, landmarks))

    slam = LeanSlam(scenario, sense(0))
    controls = scenario.problem.controls
    for k in range(steps):
        u = controls[0 if planner == "circular" else slam.greedy(controls)]
        truth = motion.step(truth, u, process[k])
        slam.x, slam.P = slam.predict(u)
        slam.correct(*sense(k + 1))


# --- children --------------------------------------------------------------------------------


def child_steps(side: str, scenario_name: str, planner: str, steps: int, repeats: int) -> dict[str, Any]:
    """Median seconds per step of ``repeats`` runs of ``side`` (``kit`` or ``lean``) after a warm-up."""
    import activeslam as slam

    scenario = slam.load_scenario(scenario_name)

    def once(length: int) -> float:
        started = time.process_time()
        if side == "kit":
            slam.simulate(scenario, slam.get_planner(planner, **PLANNERS[planner]), steps=length, seed=0)
        else:
            lean_run(scenario, planner, length, 0)
        return (time.process_time() - started) / length

    once(5)
    times = [once(steps) for _ in range(repeats)]
    return {"seconds_per_step": statistics.median(times), "runs": times}


def child_memory(steps: int) -> dict[str, Any]:
    """Peak resident set [MiB] of this process after a ``grid-100`` ``lawnmower`` run."""
    import activeslam as slam

    slam.simulate(slam.load_scenario("grid-100"), slam.get_planner("lawnmower"), steps=steps, seed=0)
    return {"peak_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024}


def environment_for(python: str) -> dict[str, str]:
    """The environment of a child of ``python``: this one's, but an interpreter other than
    this one (the baseline's) does not see this one's ``PYTHONPATH`` (which may point at a
    snapshot of this checkout, so that edits made while the benchmark runs do not leak in)."""
    if python == sys.executable:
        return dict(os.environ)
    return {name: value for name, value in os.environ.items() if name != "PYTHONPATH"}


def in_child(python: str, *arguments: str) -> dict[str, Any]:
    """Run this file's child mode with ``python``; its JSON answer."""
    done = subprocess.run(
        [python, str(HERE), "--child", *arguments],
        capture_output=True,
        text=True,
        check=False,
        env=environment_for(python),
    )
    if done.returncode != 0:
        raise RuntimeError(f"child {arguments} of {python} failed:\n{done.stderr}")
    answer: dict[str, Any] = json.loads(done.stdout.strip().splitlines()[-1])
    return answer


# --- the measurements ------------------------------------------------------------------------


def step_times(python: str, baseline: str | None, steps: int, repeats: int) -> list[dict[str, Any]]:
    """Time per step of every scenario × planner, the sides taking turns."""
    rows = []
    for scenario in SCENARIOS:
        for planner in PLANNERS:
            sides = {"kit": python, **({"baseline": baseline} if baseline else {})}
            if planner in LEAN_PLANNERS:
                sides["lean"] = python
            row: dict[str, Any] = {"scenario": scenario, "planner": planner, "steps": steps}
            for side, interpreter in sides.items():
                mode = "lean" if side == "lean" else "kit"
                answer = in_child(interpreter, "steps", mode, scenario, planner, str(steps), str(repeats))
                row[f"{side}_ms"] = 1e3 * answer["seconds_per_step"]
            for other in ("lean", "baseline"):
                if f"{other}_ms" in row:
                    row[f"{other}_over_kit"] = row[f"{other}_ms"] / row["kit_ms"]
            print(
                f"{scenario:9s} {planner:9s} kit {row['kit_ms']:7.3f} ms"
                + "".join(
                    f"   {other} {row[f'{other}_ms']:7.3f} ms ({row[f'{other}_over_kit']:.2f}× kit)"
                    for other in ("lean", "baseline")
                    if f"{other}_ms" in row
                ),
                flush=True,
            )
            rows.append(row)
    return rows


def command_of(python: str) -> list[str]:
    """The ``activeslam`` command installed beside ``python``."""
    return [str(Path(python).with_name("activeslam"))]


def study_times(python: str, baseline: str | None, repeats: int) -> list[dict[str, Any]]:
    """Wall time of ``table1 --seeds 20`` and of the ``exploration`` sweep, per checkout."""
    studies = {
        "table1 --seeds 20": lambda out: ["table1", "--seeds", "20", "--out", str(out)],
        "sweep exploration --workers 2": lambda out: [
            "sweep",
            "exploration",
            "--db",
            str(out / "exploration.sqlite"),
            "--workers",
            "2",
        ],
    }
    sides = {"kit": python, **({"baseline": baseline} if baseline else {})}
    rows = []
    for study, arguments in studies.items():
        times: dict[str, list[float]] = {side: [] for side in sides}
        for _ in range(repeats):
            for side, interpreter in sides.items():
                out = Path(tempfile.mkdtemp(prefix="closed-loop-"))
                try:
                    started = time.perf_counter()
                    subprocess.run(
                        [*command_of(interpreter), *arguments(out)],
                        check=True,
                        capture_output=True,
                        env=environment_for(interpreter),
                    )
                    times[side].append(time.perf_counter() - started)
                finally:
                    shutil.rmtree(out, ignore_errors=True)
        row: dict[str, Any] = {
            "study": study,
            **{f"{side}_s": statistics.median(t) for side, t in times.items()},
        }
        if "baseline_s" in row:
            row["kit_over_baseline"] = row["kit_s"] / row["baseline_s"]
        print(
            f"{study:30s} kit {row['kit_s']:7.1f} s"
            + (
                f"   baseline {row['baseline_s']:7.1f} s (kit {row['kit_over_baseline']:.0%} of it)"
                if baseline
                else ""
            ),
            flush=True,
        )
        rows.append(row)
    return rows


def memory(python: str, baseline: str | None) -> list[dict[str, Any]]:
    """Peak memory of a ``grid-100`` ``lawnmower`` run of each length, per checkout."""
    rows = []
    for side, interpreter in {"kit": python, **({"baseline": baseline} if baseline else {})}.items():
        peaks = {steps: in_child(interpreter, "memory", str(steps))["peak_mib"] for steps in MEMORY_STEPS}
        short, long = MEMORY_STEPS
        row = {
            "side": side,
            **{f"peak_mib_{s}": peaks[s] for s in MEMORY_STEPS},
            "ratio": peaks[long] / peaks[short],
        }
        print(
            f"{side:9s} grid-100 lawnmower peak {peaks[short]:.0f} MiB at {short} steps, "
            f"{peaks[long]:.0f} MiB at {long} ({row['ratio']:.2f}×)",
            flush=True,
        )
        rows.append(row)
    return rows


def markdown(record: dict[str, Any]) -> str:
    """The tables of docs/performance.md from a record of this benchmark."""
    lines = [
        "| scenario | planner | this checkout ms | lean loop ms | lean / this "
        "| baseline ms | baseline / this |",
        "| --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in record["step_times"]:
        lean = f"{row['lean_ms']:.3f} | {row['lean_over_kit']:.2f}×" if "lean_ms" in row else "— | —"
        base = (
            f"{row['baseline_ms']:.3f} | {row['baseline_over_kit']:.2f}×" if "baseline_ms" in row else "— | —"
        )
        lines.append(f"| {row['scenario']} | {row['planner']} | {row['kit_ms']:.3f} | {lean} | {base} |")
    lines += [
        "",
        "| checkout | peak MiB, 400 steps | peak MiB, 1500 steps | ratio |",
        "| --- | --- | --- | --- |",
    ]
    for row in record["memory"]:
        short, long = MEMORY_STEPS
        peaks = f"{row[f'peak_mib_{short}']:.0f} | {row[f'peak_mib_{long}']:.0f}"
        lines.append(f"| {row['side']} | {peaks} | {row['ratio']:.2f}× |")
    if "studies" in record:
        lines += [
            "",
            "| study | this checkout s | baseline s | this / baseline |",
            "| --- | --- | --- | --- |",
        ]
        for row in record["studies"]:
            base = (
                f"{row['baseline_s']:.0f} | {row['kit_over_baseline']:.0%}"
                if "baseline_s" in row
                else "— | —"
            )
            lines.append(f"| `activeslam {row['study']}` | {row['kit_s']:.0f} | {base} |")
    return "\n".join(lines)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--baseline", help="the python of an earlier checkout's environment, to compare with")
    parser.add_argument("--json", type=Path, default=DEFAULT_JSON)
    parser.add_argument("--steps", type=int, default=300, help="steps of each timed run")
    parser.add_argument("--repeats", type=int, default=3, help="timed runs of each case and side")
    parser.add_argument("--quick", action="store_true", help="30 steps, one repeat, no studies")
    parser.add_argument("--no-studies", action="store_true", help="skip table1 and the exploration sweep")
    parser.add_argument("--markdown", type=Path, help="print the tables of a record written before, and stop")
    parser.add_argument("--child", nargs="+", help=argparse.SUPPRESS)
    args = parser.parse_args()
    if args.markdown:
        print(markdown(json.loads(args.markdown.read_text())))
        return
    if args.child:
        mode, *rest = args.child
        if mode == "steps":
            side, scenario, planner, steps, repeats = rest
            answer = child_steps(side, scenario, planner, int(steps), int(repeats))
        else:
            answer = child_memory(int(rest[0]))
        print(json.dumps(answer))
        return
    steps, repeats = (30, 1) if args.quick else (args.steps, args.repeats)
    record: dict[str, Any] = {
        "load_average_at_start": os.getloadavg(),
        "steps": steps,
        "repeats": repeats,
        "baseline": args.baseline is not None,
        "step_times": step_times(sys.executable, args.baseline, steps, repeats),
        "memory": memory(sys.executable, args.baseline),
    }
    if not (args.quick or args.no_studies):
        record["studies"] = study_times(sys.executable, args.baseline, 1)
    record["load_average_at_end"] = os.getloadavg()
    args.json.parent.mkdir(parents=True, exist_ok=True)
    args.json.write_text(json.dumps(record, indent=1) + "\n")
    print(f"wrote {args.json}")


if __name__ == "__main__":
    main()
