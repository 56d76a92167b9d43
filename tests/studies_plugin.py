"""A test-only plugin for the studies tests, installed as a fake distribution with an
``activeslam`` entry point (see ``installed_study_plugin`` in ``test_studies.py``), so that
worker processes find it the way they find any third-party plugin.

``fragile`` drives a circle, but at its first decision it misbehaves when landmark 0's
first estimate lies east of ``threshold`` (which seeds those are follows from the seed):
``mode = "raise"`` raises, ``"exit"`` kills its worker process, ``"exit-once"`` kills it
only the first time (a flag file in the folder ``marker`` remembers), then runs normally;
``"sigkill"`` sends SIGKILL to its own process, ``"hang"`` never returns (a busy loop in
Python), and ``"system-exit"``, ``"keyboard-interrupt"`` and ``"generator-exit"`` raise
those exceptions; ``"sleep"`` sleeps ``seconds``, then drives its circle. ``marker``
given with ``"hang"``: a file ``hanging-<pid>`` is made there first, so a test sees the
hang has begun.
"""

from __future__ import annotations

import os
import signal
import time
from pathlib import Path

from activeslam import PlannerSpec, hookimpl
from activeslam_plugins.planners import Circular

BASE_EXCEPTIONS = {
    "system-exit": SystemExit(3),
    "keyboard-interrupt": KeyboardInterrupt("raised by the planner"),
    "generator-exit": GeneratorExit("raised by the planner"),
}


class Fragile(Circular):
    name = "fragile"

    def __init__(self, index=0, threshold=0.0, mode="raise", marker="", seconds=0.0):
        super().__init__(index=index)
        self.threshold = float(threshold)
        self.mode = mode
        self.marker = marker
        self.seconds = float(seconds)
        self.started = False

    def plan(self, belief, steps_left, problem):
        if not self.started:
            self.started = True
            x = float(belief.landmark_means[0, 0])
            if x > self.threshold:
                if self.mode == "raise":
                    raise RuntimeError(f"fragile: landmark 0 first seen at x = {x!r}")
                if self.mode == "exit":
                    os._exit(13)
                if self.mode == "sigkill":
                    os.kill(os.getpid(), signal.SIGKILL)
                if self.mode == "hang":
                    if self.marker:
                        (Path(self.marker) / f"hanging-{os.getpid()}").touch()
                    while True:
                        time.sleep(0.01)
                if self.mode in BASE_EXCEPTIONS:
                    raise BASE_EXCEPTIONS[self.mode]
                if self.mode == "sleep":
                    time.sleep(self.seconds)
                    return super().plan(belief, steps_left, problem)
                flag = Path(self.marker) / f"died-at-{x!r}"
                if not flag.exists():
                    flag.touch()
                    os._exit(13)
        return super().plan(belief, steps_left, problem)


@hookimpl
def activeslam_register_planners():
    return [PlannerSpec("fragile", Fragile, "a circle that fails on some seeds (tests only)")]
