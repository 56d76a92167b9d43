"""The value of looking ahead, decision by decision: greedy's regret and cheap predictors of it.

At a decision, the *regret* of greedy at horizon ``N`` is the predicted objective after
``N`` steps of greedy's choices (each the best one-step control from the predicted belief
of the step before) minus the least objective over ``U^N`` from the same belief, the
look-ahead engine's exhaustive search. Both are predictions by the engine (Assumptions II
and III): the regret is never negative, and zero where greedy's sequence is optimal.

The *predictors* are what a planner has at hand before it looks further than one step;
:data:`PREDICTORS` lists them, each with the direction in which a decision is contested.

A run records the regret at every decision when a :class:`RegretRecorder` observes it
(``simulate(..., observers=[RegretRecorder(N)])``; a sweep's ``regret_horizon``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from .belief import Belief
from .lookahead import LookaheadEngine
from .models import ROBOT_DIM, Array
from .observers import RunStart, Step
from .options import integer, one_of
from .planning import Objective, Planner

RANGE_BEARING_DIM = 2
"""Observation size of a range–bearing sensor (the bearing-only ratio needs one)."""


def predicted_belief(engine: LookaheadEngine, belief: Belief, index: int) -> Belief:
    """The belief the engine predicts after one step of control ``index`` of ``U``."""
    ((pose, cov),) = engine.rollout(belief, [index])
    mean = np.concatenate([pose, belief.mean[ROBOT_DIM:]])
    return Belief(mean, cov, belief.landmark_ids)


@dataclass(frozen=True)
class DecisionRegret:
    """Greedy against the exhaustive optimum at one decision (predicted objectives)."""

    horizon: int
    """Steps looked ahead: ``N``, or the steps left when fewer."""
    greedy_objective: float
    """Objective after ``horizon`` steps of greedy's own choices."""
    optimal_objective: float
    """Least objective over ``U^horizon``."""
    greedy_first: int
    """Row of ``U`` greedy applies now."""
    optimal_first: int
    """First control of the optimal sequence."""
    predictors: dict[str, float]
    """Every one of :data:`PREDICTORS` at this decision."""

    @property
    def regret(self) -> float:
        """``greedy_objective − optimal_objective`` (≥ 0 up to rounding)."""
        return self.greedy_objective - self.optimal_objective

    @property
    def differs(self) -> bool:
        """Whether greedy's first control is not the optimum's."""
        return self.greedy_first != self.optimal_first

    def to_dict(self) -> dict[str, Any]:
        """A JSON-ready record (the store keeps this form); a predictor that is not defined
        at this decision (NaN) is ``None``, so the record is strict JSON."""
        return {
            "horizon": self.horizon,
            "greedy_objective": self.greedy_objective,
            "optimal_objective": self.optimal_objective,
            "regret": self.regret,
            "greedy_first": self.greedy_first,
            "optimal_first": self.optimal_first,
            "differs": self.differs,
            "predictors": {k: v if math.isfinite(v) else None for k, v in self.predictors.items()},
        }


def one_step_objectives(engine: LookaheadEngine, belief: Belief) -> Array:
    """``(|U|,)`` the objective after one step of each control of ``U``, as a one-step
    search computes them (the values greedy chooses among): one batched rollout."""
    return engine.evaluate_controls(belief, engine.problem.controls[:, None, :])


def greedy_rollout(engine: LookaheadEngine, belief: Belief, horizon: int) -> tuple[tuple[int, ...], float]:
    """Greedy's own choices for ``horizon`` predicted steps and the objective after the last."""
    indices: list[int] = []
    objective = float("nan")
    for step in range(horizon):
        values = one_step_objectives(engine, belief)
        best = engine.least(values)
        indices.append(best)
        objective = float(values[best])
        if step + 1 < horizon:
            belief = predicted_belief(engine, belief, best)
    return tuple(indices), objective


def decision_regret(engine: LookaheadEngine, belief: Belief, horizon: int) -> DecisionRegret:
    """Greedy's regret at horizon ``horizon`` from ``belief``, with the predictors."""
    greedy, greedy_objective = greedy_rollout(engine, belief, horizon)
    optimum = engine.search(belief, horizon)
    return DecisionRegret(
        horizon=horizon,
        greedy_objective=greedy_objective,
        optimal_objective=optimum.objective,
        greedy_first=greedy[0],
        optimal_first=optimum.indices[0],
        predictors=measure_all(engine, belief),
    )


def relative_margin(values: np.ndarray) -> float:
    """``(second best − best) / |best|`` of the one-step objectives (0 for a single control)."""
    ordered = np.sort(values)
    return 0.0 if ordered.size < 2 else float((ordered[1] - ordered[0]) / abs(ordered[0]))


def _margin(engine: LookaheadEngine, belief: Belief, values: Array) -> float:
    return relative_margin(values)


def _spread(engine: LookaheadEngine, belief: Belief, values: Array) -> float:
    return float((values.max() - values.min()) / abs(values.min()))


def _agreement(engine: LookaheadEngine, belief: Belief, values: Array) -> float:
    return float(engine.least(values) == engine.search(belief, 2).indices[0])


def _robot_share(engine: LookaheadEngine, belief: Belief, values: Array) -> float:
    return float(np.trace(belief.robot_cov) / np.trace(belief.cov))


def _bearing_ratio(engine: LookaheadEngine, belief: Belief, values: Array) -> float:
    """Range σ over (mean range to the mapped landmarks × bearing σ); NaN without a
    range–bearing sensor or a mapped landmark."""
    noise = engine.problem.sensor.noise_cov
    if noise.shape != (RANGE_BEARING_DIM, RANGE_BEARING_DIM) or belief.num_landmarks == 0:
        return float("nan")
    ranges = np.linalg.norm(belief.landmark_means - belief.robot_mean[:2], axis=1)
    return float(np.sqrt(noise[0, 0]) / (ranges.mean() * np.sqrt(noise[1, 1])))


def _edge(engine: LookaheadEngine, belief: Belief, values: Array) -> float:
    """Mapped landmarks whose visibility one step of some control of ``U`` would change."""
    if belief.num_landmarks == 0:
        return 0.0
    root, landmarks = belief.robot_mean[None, :], belief.landmark_means
    now = engine.visible(root, landmarks)[0]
    after = engine.visible(engine.step(root, *engine.level(1)), landmarks)
    return float(np.any(after != now[None, :], axis=0).sum())


@dataclass(frozen=True)
class Predictor:
    """A cheap predictor of greedy's regret at a decision."""

    measure: Callable[[LookaheadEngine, Belief, Array], float]
    """The value at a belief, given the engine and the one-step objectives of ``U``
    (:func:`one_step_objectives`)."""
    contested_below: bool
    """Whether a decision is contested where the value is low (else where it is high)."""
    description: str
    searched_horizon: int = 0
    """The horizon of the search the measure runs beyond the one-step objectives (0: none)."""

    def contested(self, value: float, threshold: float) -> bool:
        """Whether ``value`` says the decision is contested at ``threshold`` (NaN: never)."""
        return bool(value < threshold) if self.contested_below else bool(value > threshold)


PREDICTORS: dict[str, Predictor] = {
    "margin": Predictor(_margin, True, "(second best − best) / best of the one-step objectives"),
    "spread": Predictor(_spread, True, "(worst − best) / best of the one-step objectives across U"),
    "agreement": Predictor(
        _agreement, True, "1 if the best one- and two-step first controls agree, else 0", searched_horizon=2
    ),
    "robot_share": Predictor(_robot_share, False, "trace of the robot block over trace(P)"),
    "bearing_ratio": Predictor(_bearing_ratio, False, "range σ / (mean range × bearing σ)"),
    "edge": Predictor(_edge, False, "mapped landmarks whose visibility one step could change"),
}
"""The cheap predictors by name."""


def measure_all(engine: LookaheadEngine, belief: Belief) -> dict[str, float]:
    """Every predictor's value at ``belief``."""
    values = one_step_objectives(engine, belief)
    return {name: p.measure(engine, belief, values) for name, p in PREDICTORS.items()}


def predictor(name: Any) -> Predictor:
    """The predictor called ``name``; a :class:`ConfigurationError` naming the known ones."""
    found: Predictor = one_of("predictor", name, PREDICTORS)
    return found


def objective_of(planner: Planner | None) -> Objective:
    """What ``planner`` minimises (its ``objective``), else (or with no planner) the default
    objective."""
    own = getattr(planner, "objective", None)
    if isinstance(own, Objective):
        return own
    from .registry import default_registry

    return default_registry().objective()


class RegretRecorder:
    """An observer of a run (:mod:`activeslam.observers`) that records, at every decision,
    greedy's regret at ``horizon`` (fewer where fewer steps are left) for the planner's
    objective (:func:`objective_of`): the series ``regret``, one :class:`DecisionRegret`
    per decision.

    Parameters
    ----------
    horizon : int
        ``N``, the steps greedy and the exhaustive search look ahead (at least 1).
    """

    def __init__(self, horizon: Any) -> None:
        self.horizon = integer("regret_horizon", horizon, minimum=1)
        self._engine: LookaheadEngine | None = None
        self._records: list[DecisionRegret] = []

    def start(self, run: RunStart) -> None:
        """The engine that judges this run's decisions, on its problem and objective."""
        self._engine, self._records = LookaheadEngine(run.problem, objective_of(run.planner)), []

    def observe(self, step: Step) -> None:
        """The regret of the decision at ``step`` (none at the last step)."""
        if step.steps_left > 0 and self._engine is not None:
            self._records.append(
                decision_regret(self._engine, step.belief, min(self.horizon, step.steps_left))
            )

    def results(self) -> dict[str, tuple[DecisionRegret, ...]]:
        """``{"regret": records}``, decision by decision."""
        return {"regret": tuple(self._records)}
