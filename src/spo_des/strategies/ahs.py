"""Adaptive Horizon Scaling: additive increase, multiplicative decrease (design.md §3.6)."""

from __future__ import annotations

import math
from typing import Protocol

#: How the first request is sized: Algorithm 1 as printed grows K from K_min by β
#: before the first rollout (``k_min_plus_beta``); ``k_min`` asks for K_min itself.
FIRST_HORIZONS = ("k_min_plus_beta", "k_min")


class AdaptiveHorizon:
    """K starts at ``k_min``; each request grows it by β or, after a miss, divides it.

    After a miss with error ``e_miss``: ``ρ = e_miss / ε_base``, ``K ← max(K_min, ⌊K/ρ⌋)``;
    otherwise ``K ← min(K_max, K + β)``. With ``first_horizon: k_min_plus_beta`` (Algorithm
    1 as printed) the first request is sized by the same rule, so it asks for K_min + β;
    with ``k_min`` the first request asks for K_min and the rule applies from the second.
    """

    def __init__(
        self,
        *,
        k_min: int,
        k_max: int,
        beta: int,
        epsilon_base: float,
        first_horizon: str = "k_min_plus_beta",
    ) -> None:
        if not 1 <= k_min <= k_max:
            raise ValueError(f"need 1 ≤ k_min ≤ k_max, got {k_min}, {k_max}")
        if first_horizon not in FIRST_HORIZONS:
            raise ValueError(
                f"first_horizon must be one of {FIRST_HORIZONS}, got {first_horizon!r}"
            )
        self.k_min, self.k_max, self.beta = k_min, k_max, beta
        self.epsilon_base = epsilon_base
        self.k = k_min
        self._first = first_horizon == "k_min"

    def next(self, miss_error: float | None) -> int:
        """Horizon for a new request; ``miss_error`` is the error of the miss before it."""
        if self._first:
            self._first = False
            return self.k
        if miss_error is None:
            self.k = min(self.k_max, self.k + self.beta)
        else:
            rho = miss_error / self.epsilon_base
            self.k = max(self.k_min, math.floor(self.k / rho))
        return self.k


class HorizonBounds(Protocol):
    """A strategy's AHS parameters (``SPOParams``, ``PipelinedParams``)."""

    @property
    def k_min(self) -> int: ...
    @property
    def beta(self) -> int: ...


def horizon_scaler(
    bounds: HorizonBounds, k_max: int, epsilon_base: float, *, first_horizon: str
) -> AdaptiveHorizon:
    """The scaler a strategy's ``k_min`` and ``beta`` with ``k_max`` give, a miss's error
    measured in the tube's ``epsilon_base`` (``Verifier.epsilon_base``), its first request
    sized as ``first_horizon`` says (one of ``FIRST_HORIZONS``)."""
    return AdaptiveHorizon(
        k_min=bounds.k_min,
        k_max=k_max,
        beta=bounds.beta,
        epsilon_base=epsilon_base,
        first_horizon=first_horizon,
    )
