"""The ε-tube verifier: inverse-variance weighted distance to the predicted state."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np

from spo_des.models.protocols import FloatArray


@dataclass(frozen=True)
class TubeWeights:
    """The diagonal of ``W`` for every check, and optionally the rows for chunks that start
    from a hold (design.md §3.10).

    ``after_hold[k]`` weighs the check of entry k of a chunk whose rollout began with
    SafeStop (entries past the last row use the last row); any other check uses
    ``nominal``. A plain array is a tube without ``after_hold``.
    """

    nominal: FloatArray
    after_hold: FloatArray | None = None

    def at(self, position: int | None) -> FloatArray:
        """``W`` of entry ``position`` of a chunk that started from a hold; ``None``: any
        other check (or a tube without ``after_hold``)."""
        if position is None or self.after_hold is None:
            return self.nominal
        return self.after_hold[min(position, len(self.after_hold) - 1)]


@dataclass(frozen=True)
class Tube:
    """The ε-tube an episode checks in, as numbers settled before any episode is planned
    (``spo_des.study.calibrate``, design.md §3.4): the weights W, the radius ε, and the
    hold watch's radius (§5.7). The episode's assembly only reads them."""

    weights: FloatArray | TubeWeights
    epsilon: float
    watch_epsilon: float


def nominal_weights(weights: FloatArray | TubeWeights) -> FloatArray:
    """The ``W`` diagonal of checks that do not follow a hold."""
    return weights.nominal if isinstance(weights, TubeWeights) else weights


class Verifier:
    """Checks an observed state against the state a cached action was planned for.

    ``e = sqrt((s − ŝ)ᵀ W (s − ŝ))`` with diagonal ``W`` (design.md §3.3); a hit when
    ``e ≤ epsilon_base``. With ``TubeWeights.after_hold`` the entries of a chunk that
    started from a hold are weighed by their own rows (``position``, §3.10).
    """

    def __init__(
        self,
        weights: FloatArray | TubeWeights,
        epsilon_base: float,
        components: Mapping[str, slice],
    ) -> None:
        tube = weights if isinstance(weights, TubeWeights) else TubeWeights(weights)
        self.weights = np.asarray(tube.nominal, dtype=np.float64)
        after_hold = None if tube.after_hold is None else np.asarray(tube.after_hold, np.float64)
        self._tube = TubeWeights(self.weights, after_hold)
        self.epsilon_base = float(epsilon_base)
        self.components = dict(components)

    def weights_at(self, position: int | None) -> FloatArray:
        """``W`` of entry ``position`` of a chunk that started from a hold (``TubeWeights.at``);
        ``None``: any other check."""
        return self._tube.at(position)

    def error(self, state: FloatArray, predicted: FloatArray, position: int | None = None) -> float:
        diff = state - predicted
        return float(np.sqrt(np.dot(diff * diff, self.weights_at(position))))

    def within(self, error: float) -> bool:
        return error <= self.epsilon_base

    def worst_component(
        self, state: FloatArray, predicted: FloatArray, position: int | None = None
    ) -> str:
        """The named component with the largest share of the weighted squared error."""
        contribution = (state - predicted) ** 2 * self.weights_at(position)
        best_name, best_value = "", -1.0
        for name, part in self.components.items():
            value = float(contribution[part].sum())
            if value > best_value:
                best_name, best_value = name, value
        return best_name
