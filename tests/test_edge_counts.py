"""The edge counts the metrics, not the strategies: its desk each decision, its cache each discard.

Driven through the real desk, cache, verifier and strategies (``strategy_harness``); a
strategy written as docs/extending.md says (it counts nothing) gets the same tallies.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from strategy_harness import ScriptedEdge, chunk

from spo_des.core.messages import Chunk
from spo_des.sim.cache import EdgeCache
from spo_des.sim.counters import Counters
from spo_des.sim.requests import RequestDesk
from spo_des.strategies import Decision, EdgeView, RequestSpec, Strategy


def _far() -> list[float]:
    return [5.0, 0.0]  # outside a tube of ε = 1 around the zero states of ``chunk``


def test_the_desk_counts_a_verified_strategys_hits_misses_errors_and_empty_requests():
    edge = ScriptedEdge("nftc", {"k": 3})
    edge.run(1)  # empty cache: an empty request
    edge.deliver(chunk(0, [1, 2, 3]))
    edge.run(2)  # two hits
    edge.step(_far())  # the third entry misses: flushed, asked again (no empty request)
    counters = edge.counters
    assert (counters.hits, counters.misses, counters.empty_requests) == (2, 1, 1)
    assert (counters.requests, counters.flushed) == (2, 1)
    assert counters.errors == [0.0, 0.0, pytest.approx(5.0)]


def test_an_unverified_strategy_runs_a_miss_and_it_still_counts_as_one():
    edge = ScriptedEdge("open_loop_chunk", {"k": 2})
    edge.run(1)
    edge.deliver(chunk(0, [1, 2]))
    edge.step(_far())
    edge.step()
    assert (edge.counters.hits, edge.counters.misses, edge.counters.flushed) == (1, 1, 0)


def test_blockings_checks_are_measured_but_are_no_hits_or_misses():
    edge = ScriptedEdge("blocking", {})
    edge.run(1)
    edge.deliver(chunk(0, [1]))
    edge.step(_far())
    counters = edge.counters
    assert (counters.hits, counters.misses, counters.empty_requests) == (0, 0, 1)
    assert counters.errors == [pytest.approx(5.0)]


def test_the_cache_counts_what_a_splice_replaces_and_what_a_timeline_drops():
    counters = Counters()
    cache = EdgeCache(counters=counters)
    first = chunk(0, [1, 2, 3, 4])
    cache.load_at(first, first_tick=0, now_tick=0)
    cache.load_at(chunk(1, [5, 6, 7]), first_tick=2, now_tick=1)  # replaces ticks 2, 3
    cache.load_at(chunk(2, [8, 9]), first_tick=0, now_tick=1)  # replaces all five; 0 is late
    assert counters.superseded == 2 + 5 + 1
    cache.discard(first, merged=True)
    cache.discard(first, merged=False)
    assert (counters.merged, counters.superseded) == (1, 9)
    assert cache.flush() == 1 and counters.flushed == 1


def test_what_is_left_at_the_end_is_not_counted_as_flushed():
    counters = Counters()
    cache = EdgeCache(counters=counters)
    cache.load(chunk(0, [1, 2, 3]))
    assert cache.left_at_end() == 3
    assert counters.flushed == 0 and len(cache) == 0


def test_an_empty_request_with_no_request_is_refused():
    edge = ScriptedEdge("nftc", {"k": 2})
    with pytest.raises(ValueError, match="empty request"):
        edge.desk.count(Decision(empty=True), edge.strategy)


class Counting(Strategy):
    """docs/extending.md's contract: the strategy only decides; nothing is counted here."""

    kind = "counting_test"

    def horizon(self) -> int:
        return 2

    def decide(self, observation, now_us: int) -> Decision:
        cache = self.view.cache
        if len(cache) > 0:
            entry = cache.peek()
            error, outside, culprit = self.check(observation, entry)
            if outside:
                cache.flush()
                return Decision(None, error, True, culprit, RequestSpec(2, from_hold=True))
            cache.pop()
            return Decision(entry, error)
        if self.view.is_outstanding():
            return Decision()
        return Decision(request=RequestSpec(2, from_hold=True), empty=True)


def test_a_strategy_that_counts_nothing_gets_the_same_tallies_as_a_built_in_one():
    def play(make: object) -> Counters:
        counters = Counters()
        cache = EdgeCache(counters=counters)
        desk = RequestDesk(counters)
        view = EdgeView(
            verifier=_verifier(),
            cache=cache,
            request_timeout_us=10**9,
            is_outstanding=desk.is_outstanding,
            last_request_us=desk.last_sent_us,
        )
        strategy = make(view)  # type: ignore[operator]
        sent = 0
        for tick, observation in enumerate([[0, 0], [0, 0], [0, 0], [0, 0], [5, 0], [0, 0]]):
            if tick in (1, 4):
                reply = Chunk(sent - 1, 0, np.zeros((2, 2)), np.ones((2, 2)))
                reply.delivered = True
                desk.receive(reply, strategy)
            decision = strategy.decide(np.asarray(observation, dtype=float), tick * 20_000)
            desk.count(decision, strategy)
            if desk.request(decision, np.zeros(2), tick * 20_000) is not None:
                sent += 1
        return counters

    from spo_des.strategies import make_strategy

    mine = play(lambda view: Counting(Counting.Params(), view))
    built_in = play(lambda view: make_strategy("nftc", {"k": 2}, view))
    assert mine == built_in
    assert (mine.hits, mine.misses, mine.empty_requests, mine.flushed) == (2, 1, 2, 2)


def _verifier():
    from spo_des.sim.verifier import Verifier

    return Verifier(np.ones(2), 1.0, {"x": slice(0, 2)})


def test_nothing_checked_counts_nothing():
    edge = ScriptedEdge("nftc", {"k": 2})
    edge.run(3)  # an empty request, then holds waiting for it
    assert edge.counters.errors == [] and math.isnan(edge.sent[0][1].error)
