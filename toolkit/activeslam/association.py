"""Data association: which landmark of the map, if any, each unlabelled measurement came from.

The filter is handed a step's measurements without labels and decides, for each, the
landmark it matches (a slot of the state), ``NEW`` (a landmark joins the state) or
``DROPPED`` (too close to a landmark to be a new one, too far to be it). The methods
(``[association] method`` of a scenario, :data:`METHODS`):

- ``known``: the sensor's labels are taken as they are (the paper's setting, the default);
- ``nearest``: Bailey's gated nearest neighbour (``data_associate.m`` of his EKF-SLAM
  simulator): a measurement matches, of the landmarks whose normalised innovation squared
  (NIS) is below ``gate_reject``, the one of least ``NIS + log det S``; it is new if its NIS
  to every landmark is above ``gate_augment``, else dropped. Each measurement is decided
  alone, against the prediction, so two may match one landmark;
- ``jcbb``: joint compatibility branch and bound (Neira and Tardós, 2001): the largest set
  of pairings, each landmark at most once, whose joint NIS is below the χ² quantile at
  ``gate_probability`` (of those its search compares, the least joint NIS); a measurement
  left unpaired is new or dropped by ``gate_augment`` as for ``nearest``.

Both read the prediction and its Jacobians from the sensor model itself
(:meth:`~activeslam.models.SensorModel.observe`, ``jacobians``, ``residual``): one
implementation of the model's math serves the filter's update and its association.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solve_triangular
from scipy.stats import chi2

from .errors import ConfigurationError
from .models import LANDMARK_DIM, ROBOT_DIM, Array, IntArray, SensorModel
from .options import one_of, real_number

METHODS = ("known", "nearest", "jcbb")
"""The association methods of ``[association] method``."""
DEFAULT_METHOD = "known"
DEFAULT_GATE_REJECT = 4.0
"""Bailey's ``GATE_REJECT``: the NIS below which a measurement may match a landmark."""
DEFAULT_GATE_AUGMENT = 25.0
"""Bailey's ``GATE_AUGMENT``: the NIS above which, from every landmark, a measurement is new."""
DEFAULT_GATE_PROBABILITY = 0.99
"""``jcbb``'s χ² probability: a pairing (or a set of them) is compatible when its (joint)
NIS is below the χ² quantile at this probability."""
MAX_GATE = 1e12
"""Largest gate (a NIS)."""

NEW = -1
"""The decision of a measurement that makes a new landmark."""
DROPPED = -2
"""The decision of a measurement that is dropped."""


@dataclass(frozen=True)
class AssociationSettings:
    """How the filter associates (``[association]`` of a scenario): ``method``
    (:data:`METHODS`), the gates of ``nearest`` (``gate_reject`` ≤ ``gate_augment``, both
    non-negative NIS values) and ``jcbb``'s ``gate_probability`` (in (0, 1); its
    ``gate_augment`` at least its individual gate, :meth:`check_for_sensor`); a
    :class:`ConfigurationError` naming the field otherwise. A setting of the other method
    is kept unused, so that a file can switch methods without losing its gates."""

    method: str = DEFAULT_METHOD
    gate_reject: float = DEFAULT_GATE_REJECT
    gate_augment: float = DEFAULT_GATE_AUGMENT
    gate_probability: float = DEFAULT_GATE_PROBABILITY

    def __post_init__(self) -> None:
        one_of("association.method", self.method, METHODS)
        for name in ("gate_reject", "gate_augment"):
            real_number(f"association.{name}", getattr(self, name), minimum=0.0, maximum=MAX_GATE)
        if self.method != "jcbb" and self.gate_augment < self.gate_reject:
            raise ConfigurationError(
                f"association.gate_augment must be at least gate_reject ({self.gate_reject:g}), "
                f"got {self.gate_augment!r}"
            )
        probability = real_number(
            "association.gate_probability", self.gate_probability, strictly_positive=True
        )
        if probability >= 1.0:
            raise ConfigurationError(
                f"association.gate_probability must be below 1, got {self.gate_probability!r}"
            )

    def check_for_sensor(self, obs_dim: int) -> None:
        """Under ``jcbb``, a :class:`ConfigurationError` if ``gate_augment`` is below its
        individual gate (the χ² quantile at ``gate_probability`` with ``obs_dim`` degrees of
        freedom): a measurement left unpaired but compatible with a landmark would make a
        copy of it, as ``nearest`` rules out with ``gate_reject`` ≤ ``gate_augment``."""
        if self.method != "jcbb":
            return
        gate = float(chi2.ppf(self.gate_probability, df=obs_dim))
        if self.gate_augment < gate:
            raise ConfigurationError(
                f"association.gate_augment must be at least jcbb's individual gate ({gate:.4g}, the χ² "
                f"quantile at gate_probability {self.gate_probability:g} with {obs_dim} degrees of "
                f"freedom), got {self.gate_augment!r}"
            )

    @property
    def known(self) -> bool:
        """Whether the sensor's labels are used (no association)."""
        return self.method == "known"


@dataclass(frozen=True, eq=False)
class Innovations:
    """Every measurement against every mapped landmark: the innovations ``v`` (``(n, m,
    k)``), the innovation covariances ``S`` (``(m, k, k)``, of the landmark alone with the
    robot) and the NIS ``vᵀ S⁻¹ v`` (``(n, m)``); ``h_robot``, ``h_landmark`` are the
    sensor's Jacobian blocks at the prediction (``(m, k, 3)``, ``(m, k, 2)``)."""

    v: Array
    s: Array
    nis: Array
    h_robot: Array
    h_landmark: Array


def innovations(mean: Array, cov: Array, sensor: SensorModel, z: Array) -> Innovations:
    """:class:`Innovations` of the measurements ``z`` (``(n, k)``) at the estimate ``(mean,
    cov)``, from the sensor model's prediction, Jacobians and residual.

    ``S_j = H_j P_j H_jᵀ + R`` with ``H_j = [H_robot H_landmark]`` and ``P_j`` the
    covariance of the robot and landmark ``j`` (Bailey's ``computeS``); the NIS uses
    ``S⁻¹`` as his ``compute_association`` does.
    """
    pose = mean[:ROBOT_DIM]
    landmarks = mean[ROBOT_DIM:].reshape(-1, LANDMARK_DIM)
    m = landmarks.shape[0]
    h_robot, h_landmark = sensor.jacobians(pose, landmarks)
    h = np.concatenate([h_robot, h_landmark], axis=-1)  # (m, k, 5)
    slots = np.arange(m)
    columns = np.concatenate(
        [
            np.broadcast_to(np.arange(ROBOT_DIM), (m, ROBOT_DIM)),
            ROBOT_DIM + LANDMARK_DIM * slots[:, None] + [0, 1],
        ],
        axis=1,
    )  # (m, 5): the robot's and landmark j's states
    blocks = cov[columns[:, :, None], columns[:, None, :]]  # (m, 5, 5)
    s = h @ blocks @ np.swapaxes(h, -1, -2) + sensor.noise_cov
    predicted = sensor.observe(pose, landmarks)  # (m, k)
    v = sensor.residual(z[:, None, :], predicted[None, :, :])  # (n, m, k)
    with np.errstate(all="ignore"):  # a landmark at the robot's position: NaN, never gated
        nis = np.einsum("nmi,mij,nmj->nm", v, np.linalg.inv(s), v) if m else np.zeros((z.shape[0], 0))
    return Innovations(v, s, nis, h_robot, h_landmark)


def nearest_neighbour(found: Innovations, gate_reject: float, gate_augment: float) -> IntArray:
    """Bailey's gated nearest neighbour (``data_associate.m``): per measurement, the slot
    of least ``NIS + log det S`` among those of NIS below ``gate_reject``; else
    :data:`NEW` when every NIS is above ``gate_augment`` (or the map is empty), else
    :data:`DROPPED`."""
    nis = found.nis
    n, m = nis.shape
    if m == 0:
        return np.full(n, NEW, dtype=np.int64)
    with np.errstate(all="ignore"):
        distance = np.where(nis < gate_reject, nis + np.log(np.linalg.det(found.s))[None, :], np.inf)
    decisions = np.argmin(distance, axis=1)
    left = np.flatnonzero(~np.isfinite(distance[np.arange(n), decisions]))
    decisions[left] = unpaired(found, gate_augment, left)
    return decisions


def unpaired(found: Innovations, gate_augment: float, rows: IntArray) -> IntArray:
    """:data:`NEW` or :data:`DROPPED` for the measurements ``rows`` left unmatched: new
    when their NIS to every landmark is above ``gate_augment``."""
    if found.nis.shape[1] == 0:
        return np.full(rows.shape[0], NEW, dtype=np.int64)
    outer = np.min(np.where(np.isnan(found.nis[rows]), np.inf, found.nis[rows]), axis=1)
    return np.where(outer > gate_augment, NEW, DROPPED).astype(np.int64)


class JointCompatibility:
    """Joint compatibility branch and bound (Neira and Tardós, 2001) over one step's
    measurements: :meth:`best` is the hypothesis (a slot or ``-1`` per measurement) of the
    most pairings whose joint NIS passes the χ² gate and, of those the search compares, the
    least joint NIS.

    The candidates of a measurement are the landmarks individually compatible with it (NIS
    below the ``k``-dof quantile). The joint innovation covariance of a hypothesis has the
    blocks ``H_a P_ab H_bᵀ`` (``+ R`` on the diagonal) of its landmarks ``a, b``, computed
    once per pair of candidate landmarks; a pairing joins a hypothesis by bordering the
    Cholesky factor of that matrix (its Schur complement), so a node of the search costs
    ``O(pairings²)``. The
    bounds: a measurement is left unpaired only if the measurements after it that have
    candidates could still make more pairings than the best so far (Neira and Tardós's
    bound, strict: a branch that could only equal the best is not searched, so that among
    hypotheses of the most pairings the least joint NIS is of those the search reaches); a
    pairing is searched only if its branch could beat the best (:meth:`_better`).
    """

    def __init__(self, found: Innovations, cov: Array, noise: Array, probability: float) -> None:
        n, k = found.v.shape[0], found.v.shape[2]
        self.found, self.k = found, k
        self.limits = chi2.ppf(probability, df=k * np.arange(1, n + 1))
        self.candidates = [[int(j) for j in np.argsort(row) if row[j] < self.limits[0]] for row in found.nis]
        used = sorted({j for row in self.candidates for j in row})
        self.index = {j: a for a, j in enumerate(used)}
        self.blocks = self._cross_blocks(used, cov, noise)
        # pairable[i]: how many of the measurements i, i+1, … have a candidate
        self.pairable = np.r_[np.cumsum([bool(c) for c in self.candidates][::-1])[::-1], 0].astype(int)
        self.best_pairs: tuple[tuple[int, int], ...] = ()
        self.best_nis = math.inf

    def _cross_blocks(self, used: list[int], cov: Array, noise: Array) -> Array:
        """``(c, c, k, k)``: ``H_a P_ab H_bᵀ`` for the candidate landmarks ``a, b``, ``R`` added
        on the diagonal (``S_a``)."""
        found, c = self.found, len(used)
        if c == 0:
            return np.zeros((0, 0, self.k, self.k))
        slots = np.asarray(used)
        states = np.concatenate(
            [
                np.broadcast_to(np.arange(ROBOT_DIM), (c, ROBOT_DIM)),
                ROBOT_DIM + LANDMARK_DIM * slots[:, None] + [0, 1],
            ],
            axis=1,
        )  # (c, 5)
        h = np.concatenate([found.h_robot[slots], found.h_landmark[slots]], axis=-1)  # (c, k, 5)
        p = cov[states[:, None, :, None], states[None, :, None, :]]  # (c, c, 5, 5)
        blocks = np.einsum("aki,abij,blj->abkl", h, p, h)
        blocks[np.arange(c), np.arange(c)] += noise
        return np.asarray(blocks)

    def best(self) -> IntArray:
        """The best hypothesis: per measurement its slot, or ``-1`` if unpaired."""
        self._search(0, (), np.zeros((0, 0)), np.zeros(0), 0.0)
        hypothesis = np.full(self.found.v.shape[0], -1, dtype=np.int64)
        for i, j in self.best_pairs:
            hypothesis[i] = j
        return hypothesis

    def _search(
        self, i: int, pairs: tuple[tuple[int, int], ...], factor: Array, white: Array, nis: float
    ) -> None:
        """Extend the hypothesis ``pairs`` over the measurements from ``i`` on: ``factor`` is
        the lower Cholesky factor ``L`` of its joint ``S``, ``white`` its innovation whitened
        (``L⁻¹ v``), ``nis`` = ``|L⁻¹ v|²``. A pairing joins by bordering ``L`` (``B = L⁻¹ C``
        and the factor of the Schur complement ``D − BᵀB``): stable however many join."""
        if i == len(self.candidates):
            if self._better(len(pairs), nis):
                self.best_pairs, self.best_nis = pairs, nis
            return
        used = {j for _, j in pairs}
        mine = [self.index[j] for _, j in pairs]
        reachable = len(pairs) + 1 + self.pairable[i + 1]  # pairings a branch pairing i can reach
        k = self.k
        for j in self.candidates[i]:
            if j in used or not self._better(reachable, nis):
                continue
            a = self.index[j]
            cross = self.blocks[mine, a].reshape(-1, k)  # (k·pairings, k): S's new columns
            border = solve_triangular(factor, cross, lower=True) if mine else np.zeros((0, k))
            try:
                corner = np.linalg.cholesky(self.blocks[a, a] - border.T @ border)
            except np.linalg.LinAlgError:  # not positive definite: no joint covariance
                continue
            whitened = solve_triangular(corner, self.found.v[i, j] - border.T @ white, lower=True)
            joint = nis + float(whitened @ whitened)
            if not joint < self.limits[len(pairs)] or not self._better(reachable, joint):
                continue
            n = factor.shape[0]
            extended = np.zeros((n + k, n + k))
            extended[:n, :n] = factor
            extended[n:, :n] = border.T
            extended[n:, n:] = corner
            self._search(i + 1, (*pairs, (i, j)), extended, np.concatenate([white, whitened]), joint)
        if len(pairs) + self.pairable[i + 1] > len(self.best_pairs):  # Neira and Tardós's bound
            self._search(i + 1, pairs, factor, white, nis)

    def _better(self, pairings: int, nis: float) -> bool:
        """Whether a hypothesis of ``pairings`` pairings and joint NIS ``nis`` beats the best
        so far: more pairings, or as many and a smaller NIS. A pairing whose branch cannot
        (its most pairings and least NIS: a joint NIS only grows as pairings join) is not
        searched."""
        best = len(self.best_pairs)
        return pairings > best or (pairings == best and nis < self.best_nis)


def associate(
    mean: Array, cov: Array, sensor: SensorModel, z: Array, settings: AssociationSettings
) -> IntArray:
    """The decision for each measurement of ``z`` (``(n, k)``, in the order received) at
    the estimate ``(mean, cov)``: the slot of the landmark it matches, :data:`NEW` or
    :data:`DROPPED`, by ``settings.method`` (``nearest`` or ``jcbb``)."""
    found = innovations(mean, cov, sensor, z)
    if settings.method == "nearest":
        return nearest_neighbour(found, settings.gate_reject, settings.gate_augment)
    if settings.method != "jcbb":
        raise ConfigurationError(
            f"association.method {settings.method!r} takes the sensor's labels; nothing to associate"
        )
    hypothesis = JointCompatibility(found, cov, sensor.noise_cov, settings.gate_probability).best()
    decisions = hypothesis.copy()
    left = np.flatnonzero(hypothesis < 0)
    decisions[left] = unpaired(found, settings.gate_augment, left)
    return decisions


CLUTTER = -1
"""The source of a false alarm (no landmark)."""


@dataclass(frozen=True, eq=False)
class StepAssociation:
    """One step's measurements in the order the filter received them and what became of
    each: enough to replay the run's association through another implementation.

    ``sources`` is the truth (the landmark that made each measurement, :data:`CLUTTER` for
    a false alarm), never shown to the filter; ``decisions`` the filter's (the id of the
    landmark matched, :data:`NEW` or :data:`DROPPED`); ``created`` the ids the new
    landmarks took, in order: the true landmark's when it was not yet mapped, else (a false
    alarm, or a landmark mapped already) a spurious id, at or above the world's number of
    landmarks.
    """

    k: int
    z: Array
    """``(n, obs_dim)`` the measurements (range, bearing)."""
    sources: IntArray
    decisions: IntArray
    created: IntArray

    def to_dict(self) -> dict[str, object]:
        """JSON-ready: a source ``None`` for a false alarm, a decision a landmark id,
        ``"new"`` or ``"dropped"``."""
        labels = {NEW: "new", DROPPED: "dropped"}
        return {
            "k": self.k,
            "z": self.z.tolist(),
            "sources": [None if s == CLUTTER else s for s in self.sources.tolist()],
            "decisions": [labels.get(d, d) for d in self.decisions.tolist()],
            "created": self.created.tolist(),
        }


COUNT_NAMES = ("correct", "wrong", "new", "spurious", "dropped")
"""The association counts of a run (:func:`counted`)."""


def counted(steps: tuple[StepAssociation, ...], landmarks: int) -> dict[str, int]:
    """A run's association counts over its steps: measurements matched to the landmark
    that made them (``correct``) or to another (``wrong``, a false alarm matched
    included); landmarks created of a true landmark not yet mapped (``new``) or not
    (``spurious``: a false alarm's, or a second copy of a mapped one, their ids at or
    above ``landmarks``); measurements ``dropped``."""
    counts = dict.fromkeys(COUNT_NAMES, 0)
    for step in steps:
        matched = step.decisions >= 0
        right = int(np.count_nonzero(step.decisions[matched] == step.sources[matched]))
        counts["correct"] += right
        counts["wrong"] += int(np.count_nonzero(matched)) - right
        spurious = int(np.count_nonzero(step.created >= landmarks))
        counts["new"] += step.created.shape[0] - spurious
        counts["spurious"] += spurious
        counts["dropped"] += int(np.count_nonzero(step.decisions == DROPPED))
    return counts
