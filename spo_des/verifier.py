"""The ε-tube verifier: inverse-variance weighted distance to the predicted state."""

from __future__ import annotations

from collections.abc import Mapping

import numpy as np

from spo_des.models.protocols import FloatArray


class Verifier:
    """Checks an observed state against the state a cached action was planned for.

    ``e = sqrt((s − ŝ)ᵀ W (s − ŝ))`` with diagonal ``W`` (design.md §3.3); a hit when
    ``e ≤ epsilon_base``.
    """

    def __init__(
        self,
        weights: FloatArray,
        epsilon_base: float,
        components: Mapping[str, slice],
    ) -> None:
        self.weights = np.asarray(weights, dtype=np.float64)
        self.epsilon_base = float(epsilon_base)
        self.components = dict(components)

    def error(self, state: FloatArray, predicted: FloatArray) -> float:
        diff = state - predicted
        return float(np.sqrt(np.dot(diff * diff, self.weights)))

    def within(self, error: float) -> bool:
        return error <= self.epsilon_base

    def worst_component(self, state: FloatArray, predicted: FloatArray) -> str:
        """The named component with the largest share of the weighted squared error."""
        contribution = (state - predicted) ** 2 * self.weights
        best_name, best_value = "", -1.0
        for name, part in self.components.items():
            value = float(contribution[part].sum())
            if value > best_value:
                best_name, best_value = name, value
        return best_name
