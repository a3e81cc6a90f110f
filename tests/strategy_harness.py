"""A scripted edge for strategy tests: the real request desk, cache, verifier and strategy.

The harness plays the tick loop by hand: it drives the edge's own ``RequestDesk`` (the
code ``EdgeNode`` runs: counting each decision, request building, the outstanding
tracker, stale replies) and its cache (which counts what it discards) on chunks the
test writes itself, so each test can state the exact action sequence it expects. Only
time and the network are scripted.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from spo_des.core.messages import Chunk, Request, carry_back
from spo_des.sim.cache import EdgeCache
from spo_des.sim.counters import Counters
from spo_des.sim.requests import RequestDesk
from spo_des.sim.verifier import Verifier
from spo_des.strategies import Decision, EdgeView, RequestSpec, make_strategy

D_S, D_A = 2, 2
TICK_US = 20_000


def chunk(request_id: int, values: list[float], *, obs_tick: int = 0, **fields: Any) -> Chunk:
    """A chunk whose action k is ``[values[k], 0]`` and whose states are all zero."""
    actions = np.array([[v, 0.0] for v in values])
    made = Chunk(request_id, obs_tick * TICK_US, np.zeros((len(values), D_S)), actions)
    for name, value in fields.items():
        setattr(made, name, value)
    return made


def shape(spec: RequestSpec | None) -> tuple[int, bool, bool] | None:
    """A request's (horizon, from_hold, rollout), the part most tests state."""
    return None if spec is None else (spec.horizon, spec.from_hold, spec.rollout)


@dataclass
class ScriptedEdge:
    """Ticks advance by hand; ``deliver`` hands a chunk to the edge's desk, as its drain does."""

    kind: str
    params: dict[str, Any]
    epsilon: float = 1.0
    timeout_ticks: int = 50  # request_timeout_us in ticks
    tick: int = 0
    sent: list[tuple[int, Decision]] = field(default_factory=list)
    requests: dict[int, Request] = field(default_factory=dict)

    def __post_init__(self) -> None:
        verifier = Verifier(np.ones(D_S), self.epsilon, {"x": slice(0, D_S)})
        self.counters = Counters()
        self.cache = EdgeCache(counters=self.counters)
        self.desk = RequestDesk(self.counters)
        self.view = EdgeView(
            verifier=verifier,
            cache=self.cache,
            request_timeout_us=self.timeout_ticks * TICK_US,
            is_outstanding=self.desk.is_outstanding,
            last_request_us=self.desk.last_sent_us,
            tick_us=TICK_US,
            current_tick=lambda: self.tick,
        )
        self.strategy = make_strategy(self.kind, self.params, self.view)

    @property
    def outstanding(self) -> set[int]:
        return self.desk.outstanding.ids()

    def deliver(self, reply: Chunk, *, rtt_ticks: float | None = None) -> bool:
        """The reply arrives before this tick (``delivered_us`` = obs time + RTT).

        It carries back what its request sent (as the cloud's reply does); True if the
        desk accepted it, False if it was stale.
        """
        reply.delivered = True
        request = self.requests.get(reply.request_id)
        if request is not None:
            carry_back(request, reply)
        if rtt_ticks is not None:
            reply.delivered_us = reply.obs_time_us + round(rtt_ticks * TICK_US)
        return self.desk.receive(reply, self.strategy)

    def step(self, observation: Any = None) -> Decision:
        """One tick: decide on ``observation`` (zeros by default), send what it orders."""
        state = np.zeros(D_S) if observation is None else np.asarray(observation, dtype=float)
        now_us = self.tick * TICK_US
        decision = self.strategy.decide(state, now_us)
        self.desk.count(decision, self.strategy)
        request = self.desk.request(decision, state, now_us)
        if request is not None:
            self.requests[request.request_id] = request
            self.sent.append((self.tick, decision))
        self.tick += 1
        return decision

    def run(self, ticks: int) -> list[float | None]:
        """The first action component executed at each of ``ticks`` ticks (None: hold)."""
        out: list[float | None] = []
        for _ in range(ticks):
            decision = self.step()
            out.append(None if decision.entry is None else float(decision.entry.action[0]))
        return out
