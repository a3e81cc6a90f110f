"""The edge's request bookkeeping: the request desk and the outstanding tracker (design.md §3.2).

A strategy's decision names the request it wants (a ``RequestSpec``); the desk is the
one place that turns it into the ``Request`` that is sent, counts it, tracks what is
outstanding and sorts each reply. It also counts each decision's check, so that no
strategy counts anything itself (design.md §5.2). ``EdgeNode`` runs it every tick, and
the strategy tests drive the same desk (``tests/strategy_harness.py``).
"""

from __future__ import annotations

import math

from spo_des.core.messages import Chunk, Request
from spo_des.models.protocols import FloatArray
from spo_des.sim.counters import Counters
from spo_des.strategies.base import Decision, RequestSpec, Strategy


class Outstanding:
    """The requests the edge waits for: each fresh request, with the copies resent for it.

    The first reply to any copy answers the request and all its copies, so a reply to a
    copy that is no longer outstanding is stale. Several fresh requests may be in flight
    at once (strategies that request every tick); each is answered by its own reply.
    """

    def __init__(self) -> None:
        self._request_of: dict[int, int] = {}  # request id → the fresh request it copies
        self._latest: int | None = None  # the newest fresh request

    def __bool__(self) -> bool:
        return bool(self._request_of)

    def __contains__(self, request_id: int) -> bool:
        return request_id in self._request_of

    def ids(self) -> set[int]:
        return set(self._request_of)

    def sent(self, request_id: int, *, resend: bool) -> None:
        """Track a request; a resend copies the newest fresh request if it is still awaited."""
        if resend and self._latest is not None and self._latest in self._request_of:
            self._request_of[request_id] = self._latest
        else:
            self._request_of[request_id] = request_id
            self._latest = request_id

    def supersede(self) -> None:
        """Every request in flight is abandoned: their replies will be stale."""
        self._request_of.clear()

    def answer(self, request_id: int) -> bool:
        """A reply for ``request_id`` arrived: True if it answers an awaited request."""
        fresh = self._request_of.get(request_id)
        if fresh is None:
            return False
        for copy in [r for r, f in self._request_of.items() if f == fresh]:
            del self._request_of[copy]
        return True


class RequestDesk:
    """The edge's side of the request contract, also what strategy tests drive.

    It counts each tick's decision (its check: the error, a hit or a miss; an empty
    request), turns the decision's :class:`RequestSpec` into the one :class:`Request`
    that is sent, counts it (a new request and its horizon, or a resend), tracks what is
    outstanding, and sorts each reply: accepted by the strategy, or stale and discarded.
    """

    def __init__(self, counters: Counters, robot: int = 0) -> None:
        self.counters = counters
        self.robot = robot
        self.outstanding = Outstanding()
        self.next_request_id = 0
        self.last_request_us = 0
        self.bytes_up = 0

    def is_outstanding(self) -> bool:
        """Some request still waits for its reply (``EdgeView.is_outstanding``)."""
        return bool(self.outstanding)

    def last_sent_us(self) -> int:
        """When the newest request was sent (``EdgeView.last_request_us``)."""
        return self.last_request_us

    def count(self, decision: Decision, strategy: Strategy) -> None:
        """Count a tick's ``decision``: its check and whether it asks on an empty cache.

        A check (an ``error`` that is not NaN) is a hit or, if it missed, a miss, unless
        ``strategy.counts_checks`` is off (``blocking``); its error counts either way.
        """
        if decision.empty and decision.request is None:
            raise ValueError(f"{type(strategy).__name__}: an empty request with no request")
        if not math.isnan(decision.error):
            self.counters.errors.append(decision.error)
            if strategy.counts_checks:
                if decision.miss:
                    self.counters.misses += 1
                else:
                    self.counters.hits += 1
        if decision.empty:
            self.counters.empty_requests += 1

    def request(
        self, decision: Decision, observation: FloatArray, now_us: int, *, at_rest: bool = False
    ) -> Request | None:
        """The request ``decision`` orders (None if it sends nothing), counted and tracked.

        ``at_rest``: this tick's check refuted the cloud's prediction of the rest the robot
        is in, so a request from the hold starts its chunk at the observation itself, with
        no SafeStop before it (the rest anchor, design.md §3.11).
        """
        spec = decision.request
        if spec is None:
            return None
        if decision.supersede:
            self.outstanding.supersede()
        if decision.resend:
            self.counters.resends += 1
        else:
            self.counters.requests += 1
            self.counters.horizons.append(spec.horizon)
        request = make_request(
            self.next_request_id, now_us, observation, spec, self.robot, at_rest=at_rest
        )
        self.next_request_id += 1
        self.outstanding.sent(request.request_id, resend=decision.resend)
        self.last_request_us = now_us
        self.bytes_up += request.size_bytes()
        return request

    def receive(self, chunk: Chunk, strategy: Strategy) -> bool:
        """A reply reached the edge: ``strategy`` accepts it, or it is stale. True: accepted."""
        strategy.on_reply(chunk)
        if self.outstanding.answer(chunk.request_id):
            strategy.accept(chunk)
            return True
        chunk.discarded += chunk.unused()
        self.counters.stale += chunk.horizon
        return False


def make_request(
    request_id: int,
    now_us: int,
    observation: FloatArray,
    spec: RequestSpec,
    robot: int,
    *,
    at_rest: bool = False,
) -> Request:
    """The message a request spec becomes, sent at ``now_us`` with this tick's observation.

    ``at_rest`` (the rest anchor, design.md §3.11) makes a request from the hold with no
    queued actions ``from_rest``.
    """
    return Request(
        request_id,
        now_us,
        observation,
        spec.horizon,
        spec.from_hold,
        spec.rollout,
        queued_actions=spec.queued_actions,
        start_tick=spec.start_tick,
        awaits_pull=spec.awaits_pull,
        must_go=spec.must_go,
        robot=robot,
        label=spec.label,
        spread_steps=spec.spread_steps,
        from_rest=at_rest and spec.from_hold and spec.queued_actions is None,
    )
