"""Pipelined SPO (ours): SPO's verifier and AHS with a latency-aware prefetch.

SPO as published requests a chunk only when its cache is empty or flushed, so the
robot holds for one round trip at every chunk boundary. Here the edge keeps a
round-trip estimate (``spo_des.core.rtt``, request → reply with cloud time) and, once the
time its cache still covers falls to that estimate plus a margin, sends the current
observation together with the actions still queued. The cloud rolls the observation
forward through them to the state at the hand-over tick and continues from there;
the reply is spliced into the cache by absolute tick index, and every entry is still
verified before it runs.

If the estimate says the reply cannot arrive before the cache runs dry (the chunk is
shorter than the round trip), the prefetch plans one SafeStop tick after the queued
actions instead: the rollout then starts from the rest state, as a request sent on an
empty cache does, and the chunk runs whenever it arrives after that hold.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from spo_des.core.messages import Chunk
from spo_des.core.rtt import RoundTripEstimator
from spo_des.core.units import ms_to_us
from spo_des.models.protocols import FloatArray
from spo_des.sim.cache import Entry
from spo_des.strategies.ahs import horizon_scaler
from spo_des.strategies.base import Decision, EdgeView, RequestSpec, Strategy
from spo_des.strategies.params import MAX_K, ParamError, param

AUTO = "auto"
#: The live server's bound on a prefetch's queued actions, in chunks of the largest
#: horizon: a prefetch queues about one round trip of ticks, so more than this many
#: chunks would need a round trip four chunks long, which ``k_max: auto`` is for.
PREFETCH_QUEUE_CHUNKS = 4


@dataclass(frozen=True)
class PipelinedParams:
    """AHS bounds (``k_max`` a number or ``auto``) and the prefetch margin over SRTT."""

    k_min: int = param(2, "smallest horizon; the first request's", min=1, max=MAX_K)
    k_max: int | Literal["auto"] = param(
        10, "largest horizon, or `auto`: one chunk covers the RTT estimate", min=1, max=MAX_K
    )
    beta: int = param(1, "horizon growth per request after a hit", min=1, max=MAX_K)
    rttvar_gain: float = param(4.0, "prefetch bound: SRTT + gain·RTTVAR + margin", min=0)
    margin_ms: float = param(0.0, "prefetch bound's margin (ms)", min=0)
    k_max_cap: int = param(50, "upper limit of `k_max: auto`", min="k_min", max=MAX_K)

    def __post_init__(self) -> None:
        if self.k_max != AUTO and int(self.k_max) < self.k_min:
            raise ParamError("k_max", f"k_min ({self.k_min}) must not exceed k_max ({self.k_max})")
        if self.k_max_cap < self.k_min:
            raise ParamError(
                "k_max_cap", f"expected an integer ≥ {self.k_min}, got {self.k_max_cap}"
            )


class PipelinedSPO(Strategy):
    """``spo_pipelined``: verified, AHS-sized chunks requested one round trip ahead."""

    kind = "spo_pipelined"
    Params = PipelinedParams
    params: PipelinedParams

    def __init__(self, params: PipelinedParams, view: EdgeView) -> None:
        super().__init__(params, view)
        self.auto_k_max = params.k_max == AUTO
        self.k_max_cap = params.k_max_cap
        k_max = params.k_min if self.auto_k_max else int(params.k_max)  # auto: sized per request
        # ours: its first request asks for K_min (design.md §3.6)
        self.ahs = horizon_scaler(params, k_max, view.verifier.epsilon_base, first_horizon="k_min")
        self.rtt = RoundTripEstimator()
        self.var_gain = params.rttvar_gain
        self.margin_us = ms_to_us(params.margin_ms)
        self._miss_error: float | None = None

    def horizon(self) -> int:
        return self.ahs.k

    @classmethod
    def max_horizon(cls, params: Any) -> int:
        return int(params.k_max_cap if params.k_max == AUTO else params.k_max)

    @classmethod
    def max_queued(cls, params: Any) -> int:
        """A prefetch queues the rest of the cache, about one round trip's ticks: bounded
        here by ``PREFETCH_QUEUE_CHUNKS`` chunks of the largest horizon (docs/live.md)."""
        return PREFETCH_QUEUE_CHUNKS * cls.max_horizon(params)

    def on_reply(self, chunk: Chunk) -> None:
        self.rtt.update(chunk.delivered_us - chunk.obs_time_us)

    def accept(self, chunk: Chunk) -> None:
        """Splice the reply in at its hand-over tick (now, if it was sent on a hold)."""
        now_tick = self.view.current_tick()
        first = chunk.start_tick
        if first < 0 or (chunk.after_hold and first < now_tick):
            first = now_tick  # at rest since: ŝ_1 still holds, so it runs from here
        self.view.cache.load_at(chunk, first, now_tick)

    def decide(self, observation: FloatArray, now_us: int) -> Decision:
        view = self.view
        tick = view.current_tick()
        if len(view.cache) > 0 and view.cache.peek().tick <= tick:
            entry = view.cache.peek()
            error, outside, culprit = self.check(observation, entry)
            if outside:
                view.cache.flush()
                self._miss_error = error
                # a prefetch in flight is now wrong: supersede it
                return Decision(None, error, True, culprit, self._new_request(True), supersede=True)
            view.cache.pop()
            return self._with_prefetch(Decision(entry, error), entry, tick)
        if len(view.cache) > 0 or view.is_outstanding():
            if self.resend_due(now_us) and len(view.cache) == 0:
                return Decision(request=RequestSpec(self.ahs.k, from_hold=True), resend=True)
            return Decision()  # a planned hold before a hand-over, or waiting for a reply
        return Decision(request=self._new_request(True), empty=True)

    def _with_prefetch(self, decision: Decision, entry: Entry, tick: int) -> Decision:
        """Add a prefetch to this tick's decision when the cache runs out within a round trip."""
        bound = self.rtt.bound_us(self.var_gain, self.margin_us)
        queued = self.view.cache.entries()
        if bound is None or self.view.is_outstanding():
            return decision
        if any(e.tick != tick + 1 + i for i, e in enumerate(queued)):
            return decision  # a planned hold lies ahead: prefetch once it has passed
        tick_us = self.view.tick_us
        if len(queued) * tick_us > bound:
            return decision
        # A reply delivered by tick n+j's time is seen by tick n+j; the cache covers n+1..n+q.
        on_time = math.ceil(bound / tick_us) <= len(queued) + 1
        actions = np.asarray([entry.action, *(e.action for e in queued)])
        start = tick + 1 + len(queued) + (0 if on_time else 1)
        decision.request = self._new_request(not on_time, queued_actions=actions, start_tick=start)
        return decision

    def _new_request(
        self, from_hold: bool, queued_actions: FloatArray | None = None, start_tick: int = -1
    ) -> RequestSpec:
        if self.auto_k_max:
            self._size_k_max()
        horizon = self.ahs.next(self._miss_error)
        self._miss_error = None
        return RequestSpec(
            horizon, from_hold=from_hold, queued_actions=queued_actions, start_tick=start_tick
        )

    def _size_k_max(self) -> None:
        """``k_max: auto``: one chunk must cover a round trip, K_max·Δt ≥ the estimate (+1 tick)."""
        bound = self.rtt.bound_us(self.var_gain, self.margin_us)
        if bound is None:
            return
        ahs = self.ahs
        ahs.k_max = max(ahs.k_min, min(self.k_max_cap, math.ceil(bound / self.view.tick_us) + 1))
        ahs.k = min(ahs.k, ahs.k_max)
