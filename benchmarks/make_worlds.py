"""Write the built-in benchmark worlds ``world-35``, ``random-20m``, ``grid-100`` and ``em-40``.

    python benchmarks/make_worlds.py OUTPUT_FOLDER [--held-out [N]]

The landmark coordinates are drawn once from the fixed seeds below and written into the
TOML files, so the worlds never change with numpy's generators; this script records how
they were made (docs/scenarios.md, "Benchmark worlds"). With ``--held-out`` it writes the
same four settings with landmarks drawn from other seeds (each seed plus
:data:`HELD_OUT_OFFSET`), as ``world-35-held-out.toml`` and so on; with ``--held-out N``,
draws 1 to ``N`` (seeds plus ``k`` times the offset, ``world-35-held-out-k.toml`` from the
second on): worlds on which a planner's defaults can be checked without having been chosen
on them.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

MAX_DRAWS = 100
"""Most held-out draws written at once."""
MIN_SEPARATION = 4.0
"""Landmarks of the scattered worlds lie at least this far apart [m] and from the start."""


def scattered(seed: int, count: int, low: float, high: float, start: tuple[float, float]) -> np.ndarray:
    """``count`` points uniform over the square ``[low, high]²``, drawn one by one and kept
    when at least :data:`MIN_SEPARATION` from the start and every point kept before."""
    rng = np.random.default_rng(seed)
    kept: list[np.ndarray] = []
    while len(kept) < count:
        point = rng.uniform(low, high, size=2)
        if all(np.linalg.norm(point - other) >= MIN_SEPARATION for other in [np.array(start), *kept]):
            kept.append(point)
    return np.round(np.array(kept), 2)


def jittered_grid(seed: int, side: int, spacing: float, jitter: float) -> np.ndarray:
    """A ``side × side`` grid ``spacing`` apart from ``(spacing, spacing)``, each point moved
    by up to ``jitter`` in each coordinate."""
    rng = np.random.default_rng(seed)
    grid = spacing * np.array([(i + 1, j + 1) for i in range(side) for j in range(side)], dtype=float)
    return np.round(grid + rng.uniform(-jitter, jitter, size=grid.shape), 2)


def positions(points: np.ndarray) -> str:
    rows = ",\n".join(f"    [{x:.2f}, {y:.2f}]" for x, y in points)
    return f"positions = [\n{rows},\n]"


WORLD_35 = """# world-35: 35 landmarks over 100 m x 100 m, a 20 m / 180 degree sensor, 3 m/s, 500 steps
# (in the spirit of Bailey and Nieto's EKF-SLAM simulator; coordinates: benchmarks/make_worlds.py, seed 35).

[motion]
model = "unicycle"
dt = 1.0                       # s
noise_std = [0.3, 0.05]        # δv [m/s], δγ [rad/s]: Bailey's σ_v = 0.3 m/s; 0.05 rad/s on the turn rate

[sensor]
model = "range_bearing"
noise_std = [0.1, 0.0175]      # range [m], bearing [rad]: Bailey's σ_r = 0.1 m, σ_b = 1°
max_range = 20.0               # m
field_of_view = 3.141592653589793   # 180°

[robot]
pose = [5.0, 5.0, 0.7853981633974483]   # a corner, heading into the area

[landmarks]
{positions}

[controls]                     # one speed, five turn rates
speed = 3.0                    # m/s
turn_rates = [-0.5, -0.25, 0.0, 0.25, 0.5]   # rad/s

[run]
steps = 500

[world]
bounds = [[0.0, 0.0], [100.0, 100.0]]
"""

RANDOM_20M = """# random-20m: the RIEKF active-SLAM setting: 20 m range, σ_r = σ_β = 0.04,
# odometry σ_x = σ_y = 0.03, σ_θ = 0.02, random landmarks, 500 steps
# (40 landmarks over 80 m x 80 m is our choice; coordinates: benchmarks/make_worlds.py, seed 20).

[motion]
model = "odometry"
noise_std = [0.03, 0.03, 0.02]   # σ_x [m], σ_y [m], σ_θ [rad] per step

[sensor]
model = "range_bearing"
noise_std = [0.04, 0.04]       # range [m], bearing [rad]
max_range = 20.0               # m

[robot]
pose = [40.0, 40.0, 0.0]       # the centre of the area

[landmarks]
{positions}

[controls]                     # 1 m forward per step, turning by one of five increments
set = [
    [1.0, 0.0, -0.4],
    [1.0, 0.0, -0.2],
    [1.0, 0.0, 0.0],
    [1.0, 0.0, 0.2],
    [1.0, 0.0, 0.4],
]

[run]
steps = 500

[world]
bounds = [[0.0, 0.0], [80.0, 80.0]]
"""

GRID_100 = """# grid-100: 100 landmarks on a jittered 10 x 10 grid 6 m apart, a 9 m range: dense, for scale
# (coordinates: benchmarks/make_worlds.py, seed 100).

[motion]
model = "unicycle"
dt = 1.0                       # s
noise_std = [0.05, 0.005]      # δv [m/s], δγ [rad/s]: paper-7's

[sensor]
model = "range_bearing"
noise_std = [0.2, 0.02]        # range [m], bearing [rad]
max_range = 9.0                # m

[robot]
pose = [0.0, 0.0, 0.7853981633974483]   # a corner of the grid, heading into it

[landmarks]
{positions}

[controls]                     # one speed, five turn rates
speed = 1.0                    # m/s
turn_rates = [-0.4, -0.2, 0.0, 0.2, 0.4]   # rad/s

[run]
steps = 500

[world]
bounds = [[0.0, 0.0], [66.0, 66.0]]
"""

EM_40 = """# em-40: the EM-exploration benchmark (Wang and Englot, ISRR 2017): 40 m x 40 m, 20 random
# landmarks, range 1-8 m, bearing within +-60 degrees, sigma_b = 0.5 degrees, a virtual map of
# sigma_0 = 1.2 m, 400 m of travel (coordinates: benchmarks/make_worlds.py, seed 40).

[motion]
model = "unicycle"
dt = 1.0                       # s
noise_std = [0.1, 0.0035]      # δv [m/s], δγ [rad/s]: ours (10 % of the speed; 0.2°/s)

[sensor]
model = "range_bearing"
noise_std = [0.02, 0.008726646259971648]   # range [m] (ours), bearing [rad]: 0.5°
min_range = 1.0                # m
max_range = 8.0                # m
field_of_view = 2.0943951023931953   # 120°: bearings within ±60°

[robot]
pose = [30.0, 20.0, 3.141592653589793]   # 10 m right of the centre, heading to it, as EM-exploration starts
pose_std = [0.05, 0.05, 0.00017453292519943296]   # m, m, rad (0.01°)

[landmarks]
{positions}

[controls]                     # one speed, five turn rates
speed = 1.0                    # m/s
turn_rates = [-0.5, -0.25, 0.0, 0.25, 0.5]   # rad/s

[run]
steps = 1000                   # a bound: the travel budget ends the run
max_distance = 400.0           # m

[world]
bounds = [[0.0, 0.0], [40.0, 40.0]]
prior_std = 1.2                # m: EM-exploration's sigma_0 of a virtual landmark
"""


HELD_OUT_OFFSET = 1000
"""Added to each world's seed, once per held-out draw (``draw`` times)."""


def held_out_suffix(draw: int) -> str:
    """The name's ending of a world's ``draw``-th variant: none for the built-in world (0),
    ``-held-out`` for the first held-out draw, ``-held-out-2`` and so on for the next."""
    return "" if draw == 0 else "-held-out" if draw == 1 else f"-held-out-{draw}"


def write_worlds(folder: Path, draw: int = 0) -> None:
    """Write the four worlds' TOML files into ``folder``: the built-in worlds (``draw`` 0),
    or their ``draw``-th held-out variants, with landmarks from the seeds plus ``draw`` times
    :data:`HELD_OUT_OFFSET` and names ending :func:`held_out_suffix`."""
    offset, suffix = draw * HELD_OUT_OFFSET, held_out_suffix(draw)
    worlds = {
        "world-35": WORLD_35.format(positions=positions(scattered(35 + offset, 35, 0.0, 100.0, (5.0, 5.0)))),
        "random-20m": RANDOM_20M.format(
            positions=positions(scattered(20 + offset, 40, 0.0, 80.0, (40.0, 40.0)))
        ),
        "grid-100": GRID_100.format(positions=positions(jittered_grid(100 + offset, 10, 6.0, 1.5))),
        "em-40": EM_40.format(positions=positions(scattered(40 + offset, 20, 0.0, 40.0, (30.0, 20.0)))),
    }
    note = f"# held-out variant: landmarks drawn from the seed below plus {offset}\n" if draw else ""
    folder.mkdir(parents=True, exist_ok=True)
    for name, text in worlds.items():
        (folder / f"{name}{suffix}.toml").write_text(note + text)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("folder", type=Path)
    parser.add_argument(
        "--held-out",
        nargs="?",
        const="1",
        metavar="N",
        help=f"write held-out draws 1 to N (default 1; at most {MAX_DRAWS}) instead of the built-in worlds",
    )
    args = parser.parse_args(argv)
    draws = [0]
    if args.held_out is not None:
        try:
            count = int(args.held_out)
        except ValueError:
            count = 0
        if not 1 <= count <= MAX_DRAWS:
            raise SystemExit(
                f"make_worlds: error: --held-out must be an integer from 1 to {MAX_DRAWS}, "
                f"got {args.held_out}"
            )
        draws = list(range(1, count + 1))
    try:
        for draw in draws:
            write_worlds(args.folder, draw)
    except OSError as error:
        raise SystemExit(
            f"make_worlds: error: cannot write the worlds into {args.folder}: {error.strerror}"
        ) from None
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
