"""Real-time chunking's execution schedule: frozen prefix, soft-masked blend.

Source: Black, Galliker, Levine, "Real-Time Execution of Action Chunking Flow
Policies" (RTC, 2025), §4. A chunk of ``H = k`` actions runs; once ``s`` of its steps
have executed, the next chunk is requested from the current observation. When it
arrives, its first ``d`` actions (``d`` the estimated delay in ticks, from the RTT
estimate unless given) are replaced by the current chunk's, which the robot has been
executing meanwhile, and the rest up to ``H − s`` is pulled towards the current chunk
with RTC's exponential soft mask ``W_i = c_i·(e^{c_i} − 1)/(e − 1)``,
``c_i = (H − s − i)/(H − s − d + 1)``; from ``H − s`` on the new chunk is its own.

RTC obtains the new chunk by guided flow-matching inpainting conditioned on the
frozen prefix; that needs a generative policy and is not modelled here: the cloud's
chunk is produced as usual and only the execution schedule and the blend are RTC's.
Nothing is verified.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from spo_des.messages import Chunk
from spo_des.models.protocols import FloatArray
from spo_des.rtt import RoundTripEstimator
from spo_des.strategies.base import Decision, EdgeView, RequestExtras, Strategy


def soft_mask(horizon: int, s: int, d: int) -> FloatArray:
    """RTC's guidance weights ``W_0 … W_{H−1}``: 1 on the frozen prefix, 0 after ``H − s``."""
    weights = np.zeros(horizon)
    for i in range(horizon):
        if i < d:
            weights[i] = 1.0
        elif i < horizon - s:
            c = (horizon - s - i) / (horizon - s - d + 1)
            weights[i] = c * (math.exp(c) - 1) / (math.e - 1)
    return weights


class FrozenPrefixBlend(Strategy):
    """``frozen_prefix_blend``: request every ``s`` steps, blend the overlap into the new chunk."""

    kind = "frozen_prefix_blend"
    verifies = False

    def __init__(self, params: Mapping[str, Any], view: EdgeView) -> None:
        super().__init__(params, view)
        self.k = int(self.params.get("k", 10))
        self.s = int(self.params.get("s", 5))
        delay = self.params.get("d", "auto")
        self.fixed_d = None if delay == "auto" else int(delay)
        self.rtt = RoundTripEstimator()
        self._executed_of_current = 0

    def horizon(self) -> int:
        return self.k

    def delay_ticks(self) -> int:
        """``d``: as given, or the smoothed round trip in ticks (0 before any sample)."""
        if self.fixed_d is not None:
            return self.fixed_d
        if self.rtt.srtt_us is None:
            return 0
        return math.ceil(self.rtt.srtt_us / self.view.tick_us)

    def on_reply(self, chunk: Chunk) -> None:
        self.rtt.update(chunk.delivered_us - chunk.obs_time_us)

    def accept(self, chunk: Chunk) -> None:
        now_tick = self.view.current_tick()
        first = now_tick if chunk.start_tick < 0 else chunk.start_tick
        current = {e.tick: e.action for e in self.view.cache.entries()}
        weights = soft_mask(chunk.horizon, self.s, min(self.delay_ticks(), chunk.horizon))
        blended = chunk.actions.copy()
        for i in range(chunk.horizon):
            previous = current.get(first + i)
            if previous is not None:
                blended[i] = weights[i] * previous + (1 - weights[i]) * chunk.actions[i]
        chunk.actions = blended
        self.view.counters.superseded += self.view.cache.load_at(chunk, first, now_tick)
        self._executed_of_current = 0

    def decide(self, observation: FloatArray, now_us: int) -> Decision:
        view, counters = self.view, self.view.counters
        tick = view.current_tick()
        decision = Decision()
        if self._executed_of_current >= self.s and not view.is_outstanding():
            decision.request = self._request(from_hold=False)
            decision.extras = RequestExtras(start_tick=tick)
        if len(view.cache) > 0 and view.cache.peek().tick <= tick:
            entry = view.cache.pop()
            error, outside, culprit = self.check(observation, entry)
            counters.misses += int(outside)
            counters.hits += int(not outside)
            decision.entry, decision.error, decision.miss = entry, error, outside
            decision.miss_component = culprit
            self._executed_of_current += 1
        elif decision.request is None and not view.is_outstanding():
            counters.empty_requests += 1
            decision.request = self._request(from_hold=True)
        elif decision.request is None and self.resend_due(now_us):
            counters.resends += 1
            decision.request = (self.k, True, True)
        return decision

    def _request(self, *, from_hold: bool) -> tuple[int, bool, bool]:
        self.view.counters.requests += 1
        self.view.counters.horizons.append(self.k)
        return (self.k, from_hold, True)
