"""Strategies that run verified chunks from a cache: T1-SC, NFTC, SPO, open-loop chunking."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from spo_des.models.protocols import FloatArray
from spo_des.strategies.ahs import FIRST_HORIZONS, horizon_scaler
from spo_des.strategies.base import Decision, EdgeView, RequestSpec, Strategy
from spo_des.strategies.params import MAX_K, ParamError, param


class CachedStrategy(Strategy):
    """Runs cached entries while they pass the ε-tube; requests when empty or flushed."""

    def decide(self, observation: FloatArray, now_us: int) -> Decision:
        view = self.view
        if len(view.cache) > 0:
            entry = view.cache.peek()
            error, outside, culprit = self.check(observation, entry)
            if outside and self.verifies:
                view.cache.flush()
                self.on_miss(error)
                return Decision(None, error, True, culprit, self._new_request())
            view.cache.pop()  # an unverified strategy runs it even outside the tube
            return Decision(entry, error, outside, culprit)
        if view.is_outstanding():
            if self.resend_due(now_us):
                return Decision(request=self.request_spec(self.horizon()), resend=True)
            return Decision()
        return Decision(request=self._new_request(), empty=True)

    def _new_request(self) -> RequestSpec:
        return self.request_spec(self.next_horizon())

    def request_spec(self, horizon: int) -> RequestSpec:
        """The request for ``horizon`` actions, sent as the robot holds."""
        return RequestSpec(horizon, from_hold=True)

    def on_miss(self, error: float) -> None:
        """Called after a verification failure with its error."""

    def next_horizon(self) -> int:
        """Horizon for a new request (called once per request)."""
        return self.horizon()

    @classmethod
    def max_queued(cls, params: Any) -> int:
        return 0  # a cached strategy requests from the observation alone


@dataclass(frozen=True)
class FixedParams:
    k: int = param(10, "chunk size: actions per request", min=1, max=MAX_K)


class FixedChunk(CachedStrategy, base=True):
    """A fixed horizon ``k`` (a base: NFTC, open-loop chunking, your own)."""

    Params = FixedParams
    params: FixedParams

    def horizon(self) -> int:
        return self.params.k

    @classmethod
    def max_horizon(cls, params: Any) -> int:
        return int(params.k)


class TopOneSpeculativeCache(CachedStrategy):
    """T1-SC: prefetch a single verified action."""

    kind = "t1sc"

    def horizon(self) -> int:
        return 1

    @classmethod
    def max_horizon(cls, params: Any) -> int:
        return 1


class FixedTenStepCache(FixedChunk):
    """NFTC: a fixed K-step (10 by default) verified cache."""

    kind = "nftc"


class OpenLoopChunk(FixedChunk):
    """Action chunking without verification: every cached action runs."""

    kind = "open_loop_chunk"
    verifies = False


@dataclass(frozen=True)
class SPOParams:
    """SPO's Adaptive Horizon Scaling: K from k_min, grown by beta per request, cut on a miss."""

    k_min: int = param(2, "smallest horizon", min=1, max=MAX_K)
    k_max: int = param(10, "largest horizon", min=1, max=MAX_K)
    beta: int = param(1, "horizon growth per request after a hit", min=1, max=MAX_K)
    first_horizon: str = param(
        "k_min_plus_beta",
        "the first request's horizon: K_min + β (Algorithm 1 as printed) or K_min",
        choices=FIRST_HORIZONS,
    )

    def __post_init__(self) -> None:
        if self.k_max < self.k_min:
            message = f"k_min ({self.k_min}) must not exceed k_max ({self.k_max})"
            raise ParamError(("k_max", "k_min"), message)


class SpeculativePolicyOrchestration(CachedStrategy):
    """SPO: verified cache whose horizon follows Adaptive Horizon Scaling (Algorithm 1)."""

    kind = "spo"
    Params = SPOParams
    params: SPOParams

    def __init__(self, params: SPOParams, view: EdgeView) -> None:
        super().__init__(params, view)
        self.ahs = horizon_scaler(
            params, params.k_max, view.verifier.epsilon_base, first_horizon=params.first_horizon
        )
        self._miss_error: float | None = None

    def horizon(self) -> int:
        return self.ahs.k

    @classmethod
    def max_horizon(cls, params: Any) -> int:
        return int(params.k_max)

    def on_miss(self, error: float) -> None:
        self._miss_error = error

    def next_horizon(self) -> int:
        k = self.ahs.next(self._miss_error)
        self._miss_error = None
        return k
