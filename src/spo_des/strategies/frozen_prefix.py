"""Real-time chunking's execution schedule: frozen prefix, soft-masked blend.

Source: Black, Galliker, Levine, "Real-Time Execution of Action Chunking Flow
Policies" (RTC, 2025), read in Physical-Intelligence/real-time-chunking-kinetix @cc6c5f5d
(``src/eval_flow.py``, ``src/model.py``); the fidelity table is in docs/strategies.md.
A chunk of ``H = k`` actions runs; a new chunk is requested from the current
observation every ``s`` executed steps, counted from the previous request, with one
inference in flight (RTC's inference loop is sequential). ``d``, the delay in ticks,
is given, or ``auto``: the largest round trip of the last ``delay_window`` replies, in
ticks (RTC implementations take the largest recent latency); a given ``d`` must not
exceed ``s`` (RTC asserts it). When the reply arrives, its first ``d`` actions are
frozen to the current chunk's, which the robot has been executing meanwhile, and the
rest up to ``H − s`` is pulled towards the current chunk with RTC's exponential soft
mask ``W_i = c_i·(e^{c_i} − 1)/(e − 1)``, ``c_i = (H − s − i)/(H − s − d + 1)``; the
frozen prefix is capped at ``H − s``, and from ``H − s`` on the new chunk is its own.

RTC obtains the new chunk by guided flow-matching inpainting conditioned on the
frozen prefix with these weights; that needs a generative policy and is not modelled
here: the cloud's chunk is produced as usual and the weights blend it with the
current chunk as a weighted average, ``W_i·current + (1 − W_i)·new``. Nothing is
verified.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass
from typing import Any, Literal

import numpy as np

from spo_des.core.messages import Chunk
from spo_des.models.protocols import FloatArray
from spo_des.strategies.base import Decision, EdgeView, RequestSpec, Strategy
from spo_des.strategies.params import MAX_K, ParamError, param


def soft_mask(horizon: int, s: int, d: int) -> FloatArray:
    """RTC's guidance weights ``W_0 … W_{H−1}``: 1 on the frozen prefix, 0 from ``H − s``.

    The prefix is ``min(d, H − s)`` long, as the reference's ``get_prefix_weights``.
    """
    end = horizon - s
    start = min(d, end)
    weights = np.zeros(horizon)
    for i in range(horizon):
        if i < start:
            weights[i] = 1.0
        elif i < end:
            c = (end - i) / (end - start + 1)
            weights[i] = c * (math.exp(c) - 1) / (math.e - 1)
    return weights


@dataclass(frozen=True)
class FrozenPrefixParams:
    """RTC's schedule: chunk size k, execution horizon s ≤ k, delay d in ticks or ``auto``."""

    k: int = param(30, "chunk size H: actions per request", min=1, max=MAX_K)
    s: int | None = param(
        None, "execution horizon: executed steps from one request to the next", min=1,
        max="k", default_doc="k // 2",
    )  # fmt: skip
    d: int | Literal["auto"] = param(
        "auto", "frozen prefix in ticks (≤ s), or `auto`: the largest recent round trip",
        min=0, max=MAX_K,
    )  # fmt: skip
    delay_window: int = param(10, "round trips `d: auto` takes the largest of", min=1, max=MAX_K)

    def __post_init__(self) -> None:
        if self.s is None:
            object.__setattr__(self, "s", max(1, self.k // 2))
        elif not 1 <= self.s <= self.k:
            raise ParamError("s", f"expected an integer in [1, k = {self.k}], got {self.s}")
        if self.d != "auto" and int(self.d) > int(self.s):  # type: ignore[arg-type]
            raise ParamError(("d", "s"), f"RTC needs d ≤ s, got d = {self.d} and s = {self.s}")


class FrozenPrefixBlend(Strategy):
    """``frozen_prefix_blend``: request every ``s`` steps, blend the overlap into the new chunk."""

    kind = "frozen_prefix_blend"
    Params = FrozenPrefixParams
    params: FrozenPrefixParams
    verifies = False

    def __init__(self, params: FrozenPrefixParams, view: EdgeView) -> None:
        super().__init__(params, view)
        self.k = params.k
        assert params.s is not None  # filled in by __post_init__
        self.s: int = params.s
        self.fixed_d = None if params.d == "auto" else int(params.d)
        self.round_trips_us: deque[int] = deque(maxlen=params.delay_window)
        self._executed_since_request = 0

    def horizon(self) -> int:
        return self.k

    @classmethod
    def max_horizon(cls, params: Any) -> int:
        return int(params.k)

    @classmethod
    def max_queued(cls, params: Any) -> int:
        return 0

    def delay_ticks(self) -> int:
        """``d``: as given, or the largest recent round trip in ticks (0 before any reply)."""
        if self.fixed_d is not None:
            return self.fixed_d
        if not self.round_trips_us:
            return 0
        return math.ceil(max(self.round_trips_us) / self.view.tick_us)

    def on_reply(self, chunk: Chunk) -> None:
        self.round_trips_us.append(chunk.delivered_us - chunk.obs_time_us)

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
        self.view.cache.load_at(chunk, first, now_tick)

    def decide(self, observation: FloatArray, now_us: int) -> Decision:
        view = self.view
        tick = view.current_tick()
        decision = Decision()
        if self._executed_since_request >= self.s and not view.is_outstanding():
            decision.request = RequestSpec(self.k, start_tick=tick)
        if len(view.cache) > 0 and view.cache.peek().tick <= tick:
            entry = view.cache.pop()
            error, outside, culprit = self.check(observation, entry)
            decision.entry, decision.error, decision.miss = entry, error, outside
            decision.miss_component = culprit
        elif decision.request is None and not view.is_outstanding():
            decision.request = RequestSpec(self.k, from_hold=True)
            decision.empty = True
        elif decision.request is None and self.resend_due(now_us):
            decision.request = RequestSpec(self.k, from_hold=True)
            decision.resend = True
        if decision.request is not None and not decision.resend:
            self._executed_since_request = 0
        if decision.entry is not None:
            self._executed_since_request += 1
        return decision
