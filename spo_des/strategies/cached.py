"""Strategies that run verified chunks from a cache: T1-SC, NFTC, SPO, open-loop chunking."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from spo_des.models.protocols import FloatArray
from spo_des.strategies.ahs import AdaptiveHorizon
from spo_des.strategies.base import Decision, EdgeView, Strategy


class CachedStrategy(Strategy):
    """Runs cached entries while they pass the ε-tube; requests when empty or flushed."""

    def decide(self, observation: FloatArray, now_us: int) -> Decision:
        view, counters = self.view, self.view.counters
        if len(view.cache) > 0:
            entry = view.cache.peek()
            error, outside, culprit = self.check(observation, entry)
            if outside and self.verifies:
                counters.misses += 1
                counters.flushed += view.cache.flush()
                self.on_miss(error)
                return Decision(None, error, True, culprit, self._new_request())
            view.cache.pop()
            if outside:
                counters.misses += 1  # an unverified strategy runs it anyway
            else:
                counters.hits += 1
            return Decision(entry, error, outside, culprit)
        if view.is_outstanding():
            if self.resend_due(now_us):
                counters.resends += 1
                return Decision(request=(self.current_horizon(), True, True))
            return Decision()
        counters.empty_requests += 1
        return Decision(request=self._new_request())

    def _new_request(self) -> tuple[int, bool, bool]:
        horizon = self.next_horizon()
        self.view.counters.requests += 1
        self.view.counters.horizons.append(horizon)
        return (horizon, True, True)

    def on_miss(self, error: float) -> None:
        """Called after a verification failure with its error."""

    def next_horizon(self) -> int:
        """Horizon for a new request (called once per request)."""
        return self.current_horizon()

    def current_horizon(self) -> int:
        return self.horizon()


class FixedChunk(CachedStrategy):
    """A fixed horizon ``k``."""

    def __init__(self, params: Mapping[str, Any], view: EdgeView) -> None:
        super().__init__(params, view)
        self.k = int(self.params.get("k", self.default_k))

    default_k = 10

    def horizon(self) -> int:
        return self.k


class TopOneSpeculativeCache(FixedChunk):
    """T1-SC: prefetch a single verified action."""

    kind = "t1sc"
    default_k = 1

    def __init__(self, params: Mapping[str, Any], view: EdgeView) -> None:
        super().__init__({**params, "k": 1}, view)


class FixedTenStepCache(FixedChunk):
    """NFTC: a fixed K-step (10 by default) verified cache."""

    kind = "nftc"


class OpenLoopChunk(FixedChunk):
    """Action chunking without verification: every cached action runs."""

    kind = "open_loop_chunk"
    verifies = False


class SpeculativePolicyOrchestration(CachedStrategy):
    """SPO: verified cache whose horizon follows Adaptive Horizon Scaling (Algorithm 1)."""

    kind = "spo"

    def __init__(self, params: Mapping[str, Any], view: EdgeView) -> None:
        super().__init__(params, view)
        self.ahs = AdaptiveHorizon(
            k_min=int(self.params.get("k_min", 2)),
            k_max=int(self.params.get("k_max", 10)),
            beta=int(self.params.get("beta", 1)),
            epsilon_base=view.verifier.epsilon_base,
        )
        self._miss_error: float | None = None

    def horizon(self) -> int:
        return self.ahs.k

    def on_miss(self, error: float) -> None:
        self._miss_error = error

    def next_horizon(self) -> int:
        k = self.ahs.next(self._miss_error)
        self._miss_error = None
        return k
