"""The conformance kit: property checks every planner, model and objective must pass.

Modelled on scikit-learn's ``check_estimator``. Each property is a public ``check_*``
function taking a component (its spec, or a built instance) that returns ``None`` or raises
:class:`ConformanceError` naming the component, the property and a counter-example: the
first edge case that breaks it, else the smallest drawn case hypothesis found. The checks
that apply to a component are chosen from its kind and declared capabilities:

- :func:`check_planner`, :func:`check_motion_model`, :func:`check_sensor_model` and
  :func:`check_objective` run every check that applies and report them together;
- :func:`parametrize_with_checks` makes one pytest test per (component, check);
- known failures are data: ``expected_failed_checks={check_name: reason}``.

Every check first runs fixed edge cases (headings at ±π with turns that cross it, zero and
negative speeds, the robot alone, one step left and the longest horizon, batches of unequal
shapes), then cases drawn with hypothesis under the active settings profile (the
derandomised ``ci`` profile when ``CI`` is set), with ``deadline=None``. ``max_examples``
overrides the profile's example count and ``seed`` fixes the draw. The kit keeps no example
database (it writes nothing into the working directory) unless given one as ``database``.
Names (the default problems' models, a planner's objective and capabilities) are looked
up in ``registry``, the default registry unless given.

The kit is one module per kind of component, and one they share:

- :mod:`~activeslam.testing.conformance.planners`,
  :mod:`~activeslam.testing.conformance.motion_models`,
  :mod:`~activeslam.testing.conformance.sensor_models` and
  :mod:`~activeslam.testing.conformance.objectives`: the checks of that kind, their edge
  cases and strategies, and its runner (``check_planner`` and so on);
- :mod:`~activeslam.testing.conformance.common`: errors and outcomes, how a component is
  normalised for checking, how a property runs under hypothesis, the check registry, the
  helpers more than one kind uses, ``expected_failed_checks`` and
  :func:`parametrize_with_checks`.

Every public name is importable from here, as before the split: those of ``__all__``, and
the constants the checks draw with (``MAX_STEPS_LEFT`` and the others).
"""

from __future__ import annotations

from ...registry import DEFAULT_OBJECTIVE as DEFAULT_OBJECTIVE  # the registry decides it
from .common import BATCH_SHAPES as BATCH_SHAPES
from .common import KINDS as KINDS
from .common import (
    Check,
    CheckOutcome,
    ConformanceError,
    Subject,
    checks_for,
    parametrize_with_checks,
    registered_checks,
)
from .motion_models import CONTROL_BOUND as CONTROL_BOUND
from .motion_models import NOISE_BOUND as NOISE_BOUND
from .motion_models import (
    check_motion_batch_matches_single,
    check_motion_jacobians_match_finite_differences,
    check_motion_model,
    check_motion_noise_cov_symmetric_psd,
    check_motion_step_conventions,
)
from .objectives import (
    check_objective,
    check_objective_batch_matches_single,
    check_objective_diagonal_weights,
    check_objective_loewner_monotone,
    check_objective_shapes,
)
from .planners import EDGE_BOX as EDGE_BOX
from .planners import EDGE_CONTROLS as EDGE_CONTROLS
from .planners import INVALID_STEPS_LEFT as INVALID_STEPS_LEFT
from .planners import MAX_STEPS_LEFT as MAX_STEPS_LEFT
from .planners import STREAM_SEED as STREAM_SEED
from .planners import (
    check_control_in_box,
    check_control_in_u,
    check_every_horizon,
    check_inputs_not_mutated,
    check_invalid_input_raises,
    check_objective_matches_rollout,
    check_one_instance_two_problems,
    check_plan_result_shapes,
    check_planner,
    check_same_input_same_plan,
    check_same_stream_same_plan,
    check_single_control,
    check_zero_landmarks,
)
from .sensor_models import BATCH_SPREAD as BATCH_SPREAD
from .sensor_models import EDGE_LANDMARKS as EDGE_LANDMARKS
from .sensor_models import (
    check_inverse_jacobians_match_finite_differences,
    check_inverse_observation_round_trip,
    check_sensor_batch_matches_single,
    check_sensor_jacobians_match_finite_differences,
    check_sensor_model,
    check_sensor_noise_cov_symmetric_psd,
    check_visibility_consistent_with_inverse,
)

__all__ = [
    "Check",
    "CheckOutcome",
    "ConformanceError",
    "Subject",
    "check_control_in_box",
    "check_control_in_u",
    "check_every_horizon",
    "check_inputs_not_mutated",
    "check_invalid_input_raises",
    "check_inverse_jacobians_match_finite_differences",
    "check_inverse_observation_round_trip",
    "check_motion_batch_matches_single",
    "check_motion_jacobians_match_finite_differences",
    "check_motion_model",
    "check_motion_noise_cov_symmetric_psd",
    "check_motion_step_conventions",
    "check_objective",
    "check_objective_batch_matches_single",
    "check_objective_diagonal_weights",
    "check_objective_loewner_monotone",
    "check_objective_matches_rollout",
    "check_objective_shapes",
    "check_one_instance_two_problems",
    "check_plan_result_shapes",
    "check_planner",
    "check_same_input_same_plan",
    "check_same_stream_same_plan",
    "check_sensor_batch_matches_single",
    "check_sensor_jacobians_match_finite_differences",
    "check_sensor_model",
    "check_sensor_noise_cov_symmetric_psd",
    "check_single_control",
    "check_visibility_consistent_with_inverse",
    "check_zero_landmarks",
    "checks_for",
    "parametrize_with_checks",
    "registered_checks",
]
