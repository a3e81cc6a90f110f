"""A scripted edge for strategy tests: real cache, verifier and strategy; deliveries by hand.

The harness plays the edge's part of the tick loop (drain, decide, count) on chunks
the test writes itself, so each test can state the exact action sequence it expects.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spo_des.cache import EdgeCache
from spo_des.messages import Chunk
from spo_des.strategies import Counters, Decision, EdgeView, make_strategy
from spo_des.verifier import Verifier

D_S, D_A = 2, 2
TICK_US = 20_000


def chunk(request_id: int, values: list[float], *, obs_tick: int = 0, **fields: Any) -> Chunk:
    """A chunk whose action k is ``[values[k], 0]`` and whose states are all zero."""
    actions = np.array([[v, 0.0] for v in values])
    made = Chunk(request_id, obs_tick * TICK_US, np.zeros((len(values), D_S)), actions)
    for name, value in fields.items():
        setattr(made, name, value)
    return made


@dataclass
class ScriptedEdge:
    """Ticks advance by hand; ``deliver`` hands a chunk over as the edge's drain would."""

    kind: str
    params: dict[str, Any]
    epsilon: float = 1.0
    tick: int = 0
    outstanding: set[int] = field(default_factory=set)
    next_id: int = 0
    sent: list[tuple[int, Decision]] = field(default_factory=list)

    def __post_init__(self) -> None:
        verifier = Verifier(np.ones(D_S), self.epsilon, {"x": slice(0, D_S)})
        self.cache = EdgeCache()
        self.counters = Counters()
        self.view = EdgeView(
            verifier=verifier,
            cache=self.cache,
            counters=self.counters,
            request_timeout_us=1_000_000,
            is_outstanding=lambda: bool(self.outstanding),
            last_request_us=lambda: 0,
            tick_us=TICK_US,
            current_tick=lambda: self.tick,
        )
        self.strategy = make_strategy(self.kind, self.params, self.view)

    def deliver(self, reply: Chunk, *, rtt_ticks: float | None = None) -> None:
        """The reply arrives before this tick (``delivered_us`` = obs time + RTT)."""
        reply.delivered = True
        sent = dict((i, d) for i, (_, d) in enumerate(self.sent)).get(reply.request_id)
        if sent is not None and sent.extras is not None and reply.start_tick < 0:
            # what the cloud copies from the request into its reply
            reply.start_tick = sent.extras.start_tick
            reply.after_hold = bool(sent.request and sent.request[1])
            reply.label = sent.extras.label
        if rtt_ticks is not None:
            reply.delivered_us = reply.obs_time_us + round(rtt_ticks * TICK_US)
        self.strategy.on_reply(reply)
        if self.strategy.concurrent:
            self.outstanding.discard(reply.request_id)
            self.strategy.accept(reply)
        elif reply.request_id in self.outstanding:
            self.outstanding.clear()
            self.strategy.accept(reply)
        else:
            self.counters.stale += reply.horizon

    def step(self, observation: Any = None) -> Decision:
        """One tick: decide on ``observation`` (zeros by default), record a request."""
        state = np.zeros(D_S) if observation is None else np.asarray(observation, dtype=float)
        decision = self.strategy.decide(state, self.tick * TICK_US)
        if decision.request is not None:
            if decision.extras is not None and decision.extras.supersede:
                self.outstanding.clear()
            self.outstanding.add(self.next_id)
            self.sent.append((self.tick, decision))
            self.next_id += 1
        self.tick += 1
        return decision

    def run(self, ticks: int) -> list[float | None]:
        """The first action component executed at each of ``ticks`` ticks (None: hold)."""
        out: list[float | None] = []
        for _ in range(ticks):
            decision = self.step()
            out.append(None if decision.entry is None else float(decision.entry.action[0]))
        return out
