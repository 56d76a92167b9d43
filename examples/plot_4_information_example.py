"""
The §III.A example: when moving pays
====================================

One beacon, a robot that observes it from ``(5, 5)`` and then from ``(7, 0)``. Observing
from one place forever bounds the smallest eigenvalue of the information matrix
(2.9038). Moving to a second place lifts the bound when the move adds little process
noise (50.5 with none, 3.4986 with 0.2 per pose variable) and lowers it when it adds much
(1.9605 with 0.5): moving pays only while it costs less than it shows. The curves are the
same numbers after ``n`` observations at each place, approaching those limits (dotted).
"""

import matplotlib.pyplot as plt
import numpy as np

import activeslam as slam
from activeslam.analysis import (
    PAPER_EXAMPLE,
    finite_moved_min_eigenvalue,
    observation_information,
    pose_block_noise,
    worked_example,
)

sensor = slam.load_scenario("info-example").sensor
limits = worked_example(sensor)
prior = np.diag(PAPER_EXAMPLE["prior"])
beacon = np.asarray([PAPER_EXAMPLE["beacon"]])
first = observation_information(sensor, np.asarray(PAPER_EXAMPLE["first_pose"]), beacon)
second = observation_information(sensor, np.asarray(PAPER_EXAMPLE["second_pose"]), beacon)
counts = np.unique(np.geomspace(1, 10_000, 40).astype(int))

figure, ax = plt.subplots(figsize=(7, 4.5), layout="constrained")
for index, q in enumerate(PAPER_EXAMPLE["process_noise"]):
    noise = pose_block_noise(prior.shape[0], q)
    values = [finite_moved_min_eigenvalue(prior, first, second, noise, int(n)) for n in counts]
    ax.plot(counts, values, color=f"C{index}", label=f"moved, process noise {q:g}")
    ax.axhline(limits["moved"][f"{q:g}"], color=f"C{index}", ls=":", lw=0.8)
stationary = [np.linalg.eigvalsh(prior + n * first)[0] for n in counts]
ax.plot(counts, stationary, color="black", label="stationary at (5, 5)")
ax.axhline(limits["stationary"], color="black", ls=":", lw=0.8)
ax.set(xscale="log", yscale="log", xlabel="observations at each place", ylabel="λ_min of the information")
ax.legend(fontsize="small")
print(limits)
