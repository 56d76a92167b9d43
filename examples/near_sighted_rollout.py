"""
A planner that plans with another rollout
=========================================

``hybrid``, predicting a near-sighted sensor.

The look-ahead engine predicts every child of the search through ``children`` (poses by
``step``, Jacobians, the landmarks observed). This engine counts a landmark as observed
only within ``NEAR`` metres of the predicted pose, so the planner does not count on
observations at the edge of its sensor's range; the filter still uses every observation
the sensor makes. The planner is ``hybrid`` given this engine class as its ``engine_class``.
"""

# sphinx_gallery_thumbnail_path = "figures/exploration-world-35-hybrid.png"

from __future__ import annotations

import numpy as np

from activeslam import PlannerCapabilities, PlannerSpec, hookimpl
from activeslam.lookahead import Children, Indices, LookaheadEngine, Mask
from activeslam.models import Array
from activeslam_plugins.planners import Hybrid

NEAR = 4.0
"""Distance [m] within which the rollout counts a visible landmark as observed."""


class NearSightedEngine(LookaheadEngine):
    """Predicts as the engine does, with only the visible landmarks within :data:`NEAR` observed."""

    def children(
        self,
        poses: Array,
        landmarks: Array,
        parent_of: Indices,
        controls: Array,
        seen: Mask | None = None,
    ) -> Children:
        """The children, observing the landmarks visible and within :data:`NEAR`."""
        if seen is None and landmarks.shape[0]:
            predicted = self.step(poses, parent_of, controls)
            near = np.linalg.norm(landmarks[None, :, :] - predicted[:, None, :2], axis=2) <= NEAR
            seen = np.asarray(self.problem.sensor.visible(predicted, landmarks), dtype=bool) & near
        return super().children(poses, landmarks, parent_of, controls, seen)


class NearSightedHybrid(Hybrid):
    """``hybrid``, planning with :class:`NearSightedEngine`."""

    name = "near_sighted"
    engine_class = NearSightedEngine


@hookimpl
def activeslam_register_planners() -> list[PlannerSpec]:
    """The near-sighted planner."""
    return [
        PlannerSpec(
            "near_sighted",
            NearSightedHybrid,
            "hybrid, predicting only the landmarks within 4 m as observed",
            PlannerCapabilities(looks_ahead=True, stochastic=False, uses_objective=True),
        )
    ]
