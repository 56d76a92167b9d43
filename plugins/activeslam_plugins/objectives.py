"""Built-in objectives: A-, D- and E-optimality of the whole state or the landmarks alone."""

from __future__ import annotations

from collections.abc import Callable
from functools import partial

import numpy as np

from activeslam import hookimpl
from activeslam.models import ROBOT_DIM, Array
from activeslam.specs import ObjectiveSpec


def _trace(covs: Array) -> Array:
    return np.asarray(np.trace(covs, axis1=-2, axis2=-1))


def _trace_per_state(covs: Array) -> Array:
    return _trace(covs) / covs.shape[-1]


def _logdet(covs: Array) -> Array:
    sign, value = np.linalg.slogdet(covs)
    return np.where(sign > 0, value, -np.inf)


def _max_eig(covs: Array) -> Array:
    return np.asarray(np.linalg.eigvalsh(covs)[..., -1])


class MatrixObjective:
    """An objective ``f(P)`` of the whole covariance, or of its landmark block alone."""

    def __init__(
        self,
        name: str,
        function: Callable[[Array], Array],
        landmarks_only: bool,
        weight: Callable[[int], float] | None = None,
    ) -> None:
        self.name = name
        self.function = function
        self.landmarks_only = landmarks_only
        self.weight = weight

    def diagonal_weights(self, num_states: int) -> Array | None:
        """``w`` with ``f(P) = w · diag(P)`` for the trace family, else ``None``.

        The look-ahead engine then evaluates leaves without forming the updated matrix.
        """
        if self.weight is None:
            return None
        weights = np.zeros(num_states)
        first = ROBOT_DIM if self.landmarks_only else 0
        if num_states > first:
            weights[first:] = self.weight(num_states - first)
        return weights

    def __call__(self, covs: Array) -> Array:
        """Costs of ``covs`` ``(..., n, n)``; an empty landmark block costs 0."""
        covs = np.asarray(covs, dtype=float)
        if self.landmarks_only:
            covs = covs[..., ROBOT_DIM:, ROBOT_DIM:]
            if covs.shape[-1] == 0:
                return np.zeros(covs.shape[:-2])
        return self.function(covs)

    def __repr__(self) -> str:
        return f"<objective {self.name}>"


_OBJECTIVES: list[tuple[str, Callable[[Array], Array], str, Callable[[int], float] | None, str]] = [
    ("trace", _trace, "trace(P): the paper's objective, A-optimality", lambda count: 1.0, "trace({P})"),
    (
        "trace_per_state",
        _trace_per_state,
        "trace(P)/M: Table I's figure",
        lambda count: 1.0 / count,
        "trace({P})/{M}",
    ),
    ("logdet", _logdet, "log det(P): D-optimality", None, "log det({P})"),
    ("max_eig", _max_eig, "largest eigenvalue of P: E-optimality", None, "λ_max({P})"),
]
"""Name, function, description, diagonal weights (trace family) and label (``{P}`` the
matrix, ``{M}`` its size) of each objective on the whole state."""


TRACE = MatrixObjective("trace", _trace, False, _OBJECTIVES[0][3])
"""trace(P), the default objective of the built-in planners."""


@hookimpl
def activeslam_register_objectives() -> list[ObjectiveSpec]:
    """The four objectives, on the whole state and on the landmark block."""
    specs = []
    for name, function, description, weight, label in _OBJECTIVES:
        specs.append(
            ObjectiveSpec(
                name,
                partial(MatrixObjective, name, function, False, weight),
                description,
                label.format(P="P", M="M"),
            )
        )
        specs.append(
            ObjectiveSpec(
                f"landmark_{name}",
                partial(MatrixObjective, f"landmark_{name}", function, True, weight),
                f"{description.split(':')[0]} of the landmark block alone",
                label.format(P="P_L", M="M_L"),
            )
        )
    return specs
