"""A Gymnasium environment over a scenario's closed loop, and planners as its policies.

``import activeslam.env`` registers :data:`ENV_ID` with Gymnasium (``pip install -e
".[gym]"``)::

    import gymnasium
    import activeslam.env

    env = gymnasium.make("activeslam/ActiveSlam-v0", scenario="paper-7", objective="trace")
    observation, info = env.reset(seed=0)

One episode is one run of :func:`~activeslam.simulate.simulate`: the same scenario, the
same noise streams for the same seed, driven a control at a time through a
:class:`~activeslam.simulate.ClosedLoop`. The action is a row of the control set ``U``
(``Discrete(|U|)``), or a control in the scenario's box (``Box(lower, upper)``) where it
has one. The observation is the belief (:func:`observation_space`), the reward the
decrease of an objective over the step, and :func:`planner_policy` turns any planner into
a policy that drives the environment exactly as ``simulate`` drives the planner.
"""

from __future__ import annotations

import copy
import math
from collections.abc import Callable, Mapping
from dataclasses import replace
from pathlib import Path
from typing import Any, SupportsFloat

import gymnasium
import numpy as np
from gymnasium import spaces
from gymnasium.wrappers import FlattenObservation
from numpy.typing import NDArray

from . import metrics
from .belief import Belief
from .errors import ActiveSlamError, ConfigurationError, ControlError, UnknownComponentError
from .models import LANDMARK_DIM, ROBOT_DIM
from .observers import Step
from .options import integer
from .planning import Objective, Planner, PlanningProblem, start_run
from .registry import Registry, default_registry
from .scenario import Scenario, load_scenario
from .simulate import PLANNER_STREAM, ClosedLoop, ControlRows, run_stream
from .sweepfile import MAX_SEED

ENV_ID = "activeslam/ActiveSlam-v0"
"""The environment's Gymnasium id."""

WORLD_UNCERTAINTY = "world_uncertainty"
"""The reward objective that is no plugin: :func:`~activeslam.metrics.world_uncertainty`,
the trace over the robot and every landmark of the world, an unmapped one at the
scenario's prior (so that mapping a new landmark pays)."""

RESET_OPTIONS = ("steps",)
"""What ``reset(options=...)`` takes: ``steps``, the episode's run length (default: the
environment's)."""

AGENT = "agent"
"""Who drives an episode, as its frames name the planner."""

FINITE = float(np.finfo(np.float64).max)
"""The bound of every real entry of an observation: any finite number (a belief is finite)."""

Action = int | NDArray[np.float64]
"""A row index of ``U`` (``Discrete``) or a control of the box (``Box``)."""
Measure = Callable[[Belief], float]
"""The value of the reward's objective on a belief."""


def action_space(problem: PlanningProblem) -> spaces.Discrete | spaces.Box:
    """``Box(lower, upper)`` (float64) over the problem's box of controls where it has one,
    else ``Discrete(|U|)`` over the rows of ``U``."""
    box = problem.box
    if box is None:
        return spaces.Discrete(problem.controls.shape[0])
    return spaces.Box(low=box[0], high=box[1], dtype=np.float64)


def observation_space(num_landmarks: int) -> spaces.Dict:
    """The belief over a world of ``num_landmarks`` landmarks, each padded to its slot by id.

    ``robot_mean`` ``(3,)`` and ``robot_cov`` ``(3, 3)``: the pose estimate ``[x, y, φ]``
    and its covariance; ``landmark_means`` ``(m, 2)`` and ``landmark_covs`` ``(m, 2, 2)``:
    row ``i`` the estimate of landmark ``i`` (its row in the scenario's
    ``landmarks.positions``) and its 2×2 block, zeros where the belief does not hold it;
    ``landmark_mask`` ``(m,)``: 1 where it does. The cross-covariances are left out (the
    whole belief is in the step's ``info``). Every real entry is any finite number.
    """
    m = num_landmarks

    def real(*shape: int) -> spaces.Box:
        return spaces.Box(low=-FINITE, high=FINITE, shape=shape, dtype=np.float64)

    return spaces.Dict(
        {
            "robot_mean": real(ROBOT_DIM),
            "robot_cov": real(ROBOT_DIM, ROBOT_DIM),
            "landmark_means": real(m, LANDMARK_DIM),
            "landmark_covs": real(m, LANDMARK_DIM, LANDMARK_DIM),
            "landmark_mask": spaces.MultiBinary(m),
        }
    )


def encode(belief: Belief, num_landmarks: int) -> dict[str, NDArray[Any]]:
    """The observation of ``belief`` in a world of ``num_landmarks`` landmarks
    (:func:`observation_space`): new arrays, the caller's to keep."""
    ids = np.array(belief.landmark_ids, dtype=np.intp)
    means = np.zeros((num_landmarks, LANDMARK_DIM))
    covs = np.zeros((num_landmarks, LANDMARK_DIM, LANDMARK_DIM))
    mask = np.zeros(num_landmarks, dtype=np.int8)
    if ids.size:
        slots = np.arange(ids.size)
        landmarks = belief.cov[ROBOT_DIM:, ROBOT_DIM:].reshape(ids.size, LANDMARK_DIM, ids.size, LANDMARK_DIM)
        means[ids] = belief.landmark_means
        covs[ids] = landmarks[slots, :, slots, :]  # the 2×2 block of each slot with itself
        mask[ids] = 1
    return {
        "robot_mean": belief.robot_mean.copy(),
        "robot_cov": belief.robot_cov.copy(),
        "landmark_means": means,
        "landmark_covs": covs,
        "landmark_mask": mask,
    }


def reward_measure(objective: str | Objective | None, scenario: Scenario, registry: Registry) -> Measure:
    """The value on a belief of ``objective``: a registered objective's name or an
    :class:`~activeslam.planning.Objective` (of the belief's covariance), or
    :data:`WORLD_UNCERTAINTY` (of the belief in the scenario's world); ``None``: the
    registry's default objective."""
    if objective == WORLD_UNCERTAINTY:
        landmarks, prior_std = scenario.num_landmarks, scenario.prior_std
        return lambda belief: metrics.world_uncertainty(belief, landmarks, prior_std)
    if isinstance(objective, str | None):
        try:
            cost = registry.objective(objective)
        except UnknownComponentError as exc:
            known = ", ".join([*exc.known, WORLD_UNCERTAINTY])
            raise ConfigurationError(f"objective: unknown objective {objective!r}; known: {known}") from None
    elif isinstance(objective, Objective):
        cost = objective
    else:
        raise ConfigurationError(f"objective must be an objective's name or an Objective, got {objective!r}")
    return lambda belief: float(cost(belief.cov))


def objective_name(objective: str | Objective | None, registry: Registry) -> str:
    """The name the environment reports its objective by."""
    if isinstance(objective, str):
        return objective
    return objective.name if objective is not None else registry.objective().name


class ActiveSlamEnv(gymnasium.Env[dict[str, Any], Any]):
    """Active SLAM on one scenario as a Gymnasium environment.

    Parameters
    ----------
    scenario
        A built-in scenario's name, a scenario TOML file, or a built
        :class:`~activeslam.scenario.Scenario`.
    objective
        What the reward counts down: a registered objective's name (``trace``,
        ``logdet``, …; ``activeslam plugins`` lists them), an
        :class:`~activeslam.planning.Objective`, or :data:`WORLD_UNCERTAINTY`. Default: the
        registry's default objective, ``trace``.
    steps
        The run length ``N`` of an episode (default: the scenario's ``[run] steps``).
    render_mode
        ``"rgb_array"``: :meth:`render` returns the frame ``activeslam animate`` draws; or
        ``None``.
    registry
        Where scenario models and objectives are looked up (default: the default registry).

    Raises
    ------
    ConfigurationError
        If the scenario associates measurements itself (``[association] method`` other
        than ``known``): the observation holds each landmark at its id, and a map with
        spurious landmarks has more than the world's.

    Notes
    -----
    **Action**: :func:`action_space`. **Observation**: :func:`observation_space`.
    **Reward**: ``f(P_k|k) − f(P_k+1|k+1)`` of the objective ``f``, so an episode's return
    is ``f(P_0) − f(P_N)``. **Termination**: at the run length ``N``, or earlier at the
    scenario's ``[run] max_distance``; an episode is never truncated here (Gymnasium's
    ``TimeLimit`` wrapper does that, ``gymnasium.make(..., max_episode_steps=…)``).

    **Info**, at reset and every step: ``k``; ``steps_left`` (``N − k``); ``objective``,
    ``f`` of the belief at ``k`` (at the last step, the terminal value); ``belief``, the
    whole belief as arrays (``mean`` ``(M,)``, ``cov`` ``(M, M)``, the filter's own,
    read-only; ``landmark_ids``; in state slot order), what a planner plans from;
    ``true_pose``. At a step also ``control``, the control applied. At reset also
    ``seed``, the episode's, and ``problem``, the
    :class:`~activeslam.planning.PlanningProblem` (what :func:`planner_policy` starts a
    planner for).

    **Seeding**: ``reset(seed=s)`` makes the episode of ``simulate(scenario, planner,
    seed=s)``: the same noise streams. ``reset()`` without a seed draws the episode's seed
    from the environment's generator (so a first seeded reset fixes all that follow).
    """

    metadata = {"render_modes": ["rgb_array"], "render_fps": 8}  # noqa: RUF012 (Gymnasium's Env declares it so)

    def __init__(
        self,
        scenario: str | Path | Scenario = "paper-7",
        *,
        objective: str | Objective | None = None,
        steps: int | None = None,
        render_mode: str | None = None,
        registry: Registry | None = None,
    ) -> None:
        self.registry = registry or default_registry()
        self.scenario = (
            scenario if isinstance(scenario, Scenario) else load_scenario(scenario, registry=self.registry)
        )
        if not self.scenario.association.known:
            raise ConfigurationError(
                "scenario: the observation holds each landmark at its own id, which needs [association] "
                f"method = 'known', got {self.scenario.association.method!r}"
            )
        if render_mode is not None and render_mode not in self.metadata["render_modes"]:
            raise ConfigurationError(f"render_mode must be 'rgb_array' or None, got {render_mode!r}")
        self.steps = self.scenario.steps if steps is None else integer("steps", steps, minimum=1)
        self.render_mode = render_mode
        self.problem = self.scenario.problem
        self.measure = reward_measure(objective, self.scenario, self.registry)
        self.objective_name = objective_name(objective, self.registry)
        self.action_space = action_space(self.problem)
        self.observation_space = observation_space(self.scenario.num_landmarks)
        self._loop: ClosedLoop | None = None
        self._step: Step | None = None
        self._value = math.nan

    def reset(
        self, *, seed: int | None = None, options: dict[str, Any] | None = None
    ) -> tuple[dict[str, NDArray[Any]], dict[str, Any]]:
        """Start an episode: the run of ``seed`` (drawn from the environment's generator
        when ``None``) at ``k = 0``.

        Raises
        ------
        ConfigurationError
            If ``seed`` is not an integer in ``0 … 2⁶³ − 1``, ``options`` is not a
            mapping, or it holds a key other than :data:`RESET_OPTIONS` or a bad value.
        """
        if seed is not None:
            integer("seed", seed, minimum=0, maximum=MAX_SEED)
        steps = self._checked_options(options)
        super().reset(seed=seed)
        episode_seed = int(seed) if seed is not None else int(self.np_random.integers(MAX_SEED))
        self._loop = ClosedLoop(self.scenario, steps=steps, seed=episode_seed)
        self._step = Step(0, self._loop.steps, self._loop.belief, self._loop.true_pose)
        self._value = self.measure(self._step.belief)
        info = self._info(self._step)
        info["seed"], info["problem"] = episode_seed, self.problem
        return encode(self._step.belief, self.scenario.num_landmarks), info

    def step(
        self, action: Action
    ) -> tuple[dict[str, NDArray[Any]], SupportsFloat, bool, bool, dict[str, Any]]:
        """Apply ``action``, a row index of ``U`` or a control of the box.

        Raises
        ------
        ControlError
            If ``action`` is not in the action space, or the episode has not started or
            has ended (call :meth:`reset`); nothing was changed.
        FilterError
            If the filter step would leave an invalid estimate (the episode ends).
        """
        loop = self._loop
        if loop is None or loop.done:
            raise ControlError("the episode has not started or has ended: call reset() first")
        row, control = self._checked_action(action)
        step = loop.step(control if row is None else row)
        value = self.measure(step.belief)
        reward, self._value, self._step = self._value - value, value, step
        info = self._info(step)
        info["control"] = control
        return encode(step.belief, self.scenario.num_landmarks), reward, loop.done, False, info

    def render(self) -> NDArray[np.uint8] | None:
        """The frame ``activeslam animate`` draws at the current step, ``(height, width,
        3)`` RGB (``render_mode="rgb_array"``); ``None`` for no render mode."""
        if self.render_mode is None:
            return None
        if self._loop is None or self._step is None:
            raise ControlError("nothing to render before reset()")
        from .plot import animation_title, figure_pixels, metric_label, run_figure

        run = replace(self._loop.record(), planner=AGENT)
        label = metric_label(self.objective_name, self.registry)
        title = animation_title(run, self._step.k, label, self._value, self._loop.steps)
        return figure_pixels(run_figure(run, sensor=self.scenario.sensor, title=title))

    def _checked_action(self, action: Any) -> tuple[int | None, NDArray[np.float64]]:
        """``(row of U, control)`` of a ``Discrete`` action, ``(None, control)`` of a
        ``Box`` one; :class:`ControlError` for an action outside the space."""
        space = self.action_space
        if isinstance(space, spaces.Discrete):
            if isinstance(action, np.ndarray | np.generic) and action.shape == ():
                action = action.item()  # a 0-d integer array, as vector environments pass
            if isinstance(action, int) and not isinstance(action, bool) and 0 <= action < space.n:
                return action, self.problem.controls[action].copy()
        elif isinstance(action, int | float | np.number | np.ndarray | list | tuple):
            try:
                control = np.array(action, dtype=float)
            except (TypeError, ValueError):
                control = np.empty(0)
            if space.contains(control):
                return None, control
        raise ControlError(f"action {action!r} is not in the action space {space}")

    def _info(self, step: Step) -> dict[str, Any]:
        belief = step.belief
        return {
            "k": step.k,
            "steps_left": step.steps_left,
            "objective": self._value,
            "belief": {  # the filter's own arrays, read-only: fresh every step, never written
                "mean": belief.mean,
                "cov": belief.cov,
                "landmark_ids": np.array(belief.landmark_ids, dtype=np.int64),
            },
            "true_pose": np.array(step.true_pose),
        }

    def _checked_options(self, options: Any) -> int:
        """The episode's run length from ``reset``'s ``options``."""
        if options is None:
            return self.steps
        if not isinstance(options, Mapping):
            raise ConfigurationError(f"reset options must be a dict, got {options!r}")
        for key in options:
            if key not in RESET_OPTIONS:
                raise ConfigurationError(f"unknown reset option {key!r}; known: {', '.join(RESET_OPTIONS)}")
        return integer("options['steps']", options.get("steps", self.steps), minimum=1)


class FlatBelief(FlattenObservation):
    """The observation as one float64 vector, for simple agents: Gymnasium's
    ``FlattenObservation`` of :func:`observation_space`, with :attr:`layout` saying where
    each part sits."""

    def __init__(self, env: gymnasium.Env[dict[str, NDArray[Any]], Action]) -> None:
        super().__init__(env)
        dict_space = env.observation_space
        assert isinstance(dict_space, spaces.Dict)
        self.layout: dict[str, slice] = {}
        """The slice of the vector that holds each part of the observation, by name."""
        start = 0
        for name, part in dict_space.items():
            size = spaces.flatdim(part)
            self.layout[name] = slice(start, start + size)
            start += size


class PlannerPolicy:
    """A planner as a policy: ``action = policy(observation, info)``.

    At an episode's first step (``info`` from ``reset``, which holds ``problem`` and
    ``seed``) it makes a private copy of the planner and starts it for the run as
    :func:`~activeslam.simulate.simulate` does (a stochastic planner gets the run's
    planner stream), then plans each step from ``info``'s belief and steps left. So the
    episode is ``simulate``'s run, bit for bit.
    """

    def __init__(self, planner: Planner) -> None:
        if not isinstance(planner, Planner):
            raise ConfigurationError(
                f"planner must be a Planner (build one by name with activeslam.get_planner), got {planner!r}"
            )
        self.planner = planner
        self.name: str = getattr(planner, "name", type(planner).__name__)
        self._chooser: Planner | None = None
        self._rows: ControlRows | None = None

    def __call__(self, observation: Any, info: Mapping[str, Any]) -> Action:
        """The planner's decision at the step of ``info``: a row index of ``U`` for a
        problem without a box of controls, else the control.

        Raises
        ------
        ActiveSlamError
            If no episode was started (the first call must pass ``reset``'s ``info``),
            ``info`` is not an :class:`ActiveSlamEnv`'s, or its belief is invalid
            (:func:`shown_belief`).
        ConfigurationError
            If the planner returns a control that is not in ``U`` (nor in its box).
        """
        if "problem" in info:
            problem = info["problem"]
            self._chooser, self._rows = copy.deepcopy(self.planner), ControlRows(problem)
            start_run(self._chooser, problem, run_stream(int(info["seed"]), PLANNER_STREAM))
        if self._chooser is None or self._rows is None:
            raise ActiveSlamError("a planner policy starts at an episode's first step: pass reset()'s info")
        try:
            belief = shown_belief(info["belief"])
            steps_left = int(info["steps_left"])
        except (KeyError, TypeError, AttributeError):
            raise ActiveSlamError("info must be an ActiveSlamEnv's (belief and steps_left)") from None
        except ValueError as exc:
            raise ActiveSlamError(f"info's belief: {exc}") from None
        problem = self._rows.problem
        result = self._chooser.plan(belief, steps_left, problem)
        row = self._rows.row_of(result, self.name)
        if problem.box is None:
            return row
        return problem.controls[row].copy() if row >= 0 else np.array(result.control, dtype=float)


def shown_belief(shown: Mapping[str, Any]) -> Belief:
    """The :class:`~activeslam.belief.Belief` of ``info["belief"]``: taken as it is when its
    arrays are the read-only ones the environment hands out (the filter's own estimate,
    checked by the filter), checked again (a ``ValueError`` naming what is wrong) when
    they are arrays that can have been written."""
    mean, cov, ids = shown["mean"], shown["cov"], tuple(shown["landmark_ids"].tolist())
    arrays = isinstance(mean, np.ndarray) and isinstance(cov, np.ndarray)
    if arrays and not (mean.flags.writeable or cov.flags.writeable):
        return Belief.trusted(mean, cov, ids)
    return Belief(mean, cov, ids)


def planner_policy(planner: Planner) -> PlannerPolicy:
    """``planner`` as a policy of :class:`ActiveSlamEnv` (:class:`PlannerPolicy`)."""
    return PlannerPolicy(planner)


if ENV_ID not in gymnasium.registry:
    gymnasium.register(id=ENV_ID, entry_point=f"{__name__}:ActiveSlamEnv")
