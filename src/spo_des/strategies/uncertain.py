"""``spo_uncertain``: SPO whose horizon is sized from the model's own predicted error.

AHS (``spo``) learns that K was too long only after a miss has cost a flush and a round
trip. A model that knows where it is unsure can size the chunk before the miss
(design.md §3.12): every request asks the reply to carry the model's predicted RMS
error ``σ_j`` of the chunk's states j = 0 … K_max − 1, in the tube's units. The next
request asks for the largest K in [K_min, K_max] whose last checked state's bound
``c·σ_{K−1}`` stays inside the tube, ``c·σ ≤ ε_base``; a miss still cuts K by AHS's rule
(``K ← max(K_min, ⌊K/ρ⌋)``), and the next reply sizes it again.

The factor ``c`` is the bound's calibration: an error whose components are independent
and Gaussian, of RMS σ in the tube's weighted distance, stays below
``c·σ = σ·√(χ²_{d, q}/d)`` with probability ``q`` (``d`` the state's dimension). That is
exact for the degraded oracle, whose error is drawn that way (design.md §4.8); a model
that reports no spread (the learned models, this round) leaves the strategy as ``spo``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.stats import chi2

from spo_des.core.messages import Chunk
from spo_des.strategies.base import EdgeView, RequestSpec
from spo_des.strategies.cached import SpeculativePolicyOrchestration, SPOParams
from spo_des.strategies.params import param


@dataclass(frozen=True)
class UncertainParams(SPOParams):
    """SPO's bounds (the paper's K_min 2, K_max 10, β 1) and the bound's coverage."""

    quantile: float = param(
        0.95,
        "coverage q of the predicted bound c·σ, c = √(χ²_{d,q}/d): a Gaussian error of "
        "RMS σ stays below it with probability q; in [0.5, 0.9999]",
        min=0.5,
        max=0.9999,
    )


def bound_factor(quantile: float, dimension: int) -> float:
    """``c = √(χ²_{d, q}/d)``: the RMS-to-quantile factor of a d-dimensional Gaussian error."""
    return math.sqrt(float(chi2.ppf(quantile, dimension)) / dimension)


def trusted_horizon(spread: np.ndarray, factor: float, epsilon: float, k_min: int) -> int:
    """The largest K whose states 0 … K−1 all have ``factor·σ_j ≤ epsilon`` (at least
    ``k_min``, at most ``len(spread)``)."""
    inside = factor * np.asarray(spread, dtype=np.float64) <= epsilon
    outside = np.flatnonzero(~inside)
    k = int(outside[0]) if outside.size else int(inside.shape[0])
    return max(k_min, min(k, int(inside.shape[0])))


class UncertainSPO(SpeculativePolicyOrchestration):
    """``spo_uncertain``: K from the last reply's predicted spread; AHS's cut on a miss."""

    kind = "spo_uncertain"
    Params = UncertainParams
    params: UncertainParams
    wants_spread = True

    def __init__(self, params: UncertainParams, view: EdgeView) -> None:
        super().__init__(params, view)
        dimension = int(view.verifier.weights.shape[0])
        self.factor = bound_factor(params.quantile, dimension)
        self._trusted: int | None = None  # from the last reply that carried a spread

    def on_reply(self, chunk: Chunk) -> None:
        if chunk.spread is not None and chunk.spread.size:
            self._trusted = trusted_horizon(
                chunk.spread, self.factor, self.view.verifier.epsilon_base, self.params.k_min
            )

    def next_horizon(self) -> int:
        if self._miss_error is not None or self._trusted is None:
            return super().next_horizon()  # AHS: a miss's cut, or no spread yet
        self.ahs.k = self._trusted
        return self.ahs.k

    def request_spec(self, horizon: int) -> RequestSpec:
        return RequestSpec(horizon, from_hold=True, spread_steps=self.params.k_max)
