"""The edge's request desk, driven through real strategies: counting, copies, stale replies."""

from __future__ import annotations

from strategy_harness import ScriptedEdge, chunk, shape


def test_a_reply_no_longer_outstanding_is_stale_for_a_strategy_that_requests_every_tick():
    edge = ScriptedEdge("temporal_ensemble", {"k": 3, "m": 0.5})
    edge.run(2)  # requests 0 and 1 in flight
    first = chunk(0, [10, 11, 12], label=0)
    assert edge.deliver(first) is True
    assert edge.outstanding == {1}  # the other request still waits
    again = chunk(0, [10, 11, 12], label=0)  # a duplicate of the answered request
    assert edge.deliver(again) is False
    assert (edge.counters.stale, again.discarded) == (3, 3)
    assert edge.deliver(chunk(7, [1, 2, 3])) is False  # never sent
    assert edge.counters.stale == 6


def test_requests_and_horizons_are_counted_by_the_desk_once_per_request():
    edge = ScriptedEdge("nftc", {"k": 4})
    edge.run(1)
    assert (edge.counters.requests, edge.counters.horizons, edge.counters.resends) == (1, [4], 0)
    edge.deliver(chunk(0, [1, 2, 3, 4]))
    assert edge.run(4) == [1, 2, 3, 4]
    edge.run(1)  # empty again: a new request
    assert (edge.counters.requests, edge.counters.horizons) == (2, [4, 4])
    assert edge.desk.bytes_up == 2 * (32 + 4 * 2)  # header + a 2-float observation each


def test_a_resent_copy_and_its_original_are_answered_by_the_first_reply():
    edge = ScriptedEdge("nftc", {"k": 2}, timeout_ticks=3)
    assert edge.run(3) == [None, None, None]
    decision = edge.step()  # tick 3: no reply for 3 ticks → resend
    assert decision.resend and shape(decision.request) == (2, True, True)
    assert edge.outstanding == {0, 1}
    assert (edge.counters.requests, edge.counters.resends, edge.counters.horizons) == (1, 1, [2])
    assert edge.deliver(chunk(1, [5, 6], obs_tick=3)) is True  # the copy's reply answers both
    assert edge.outstanding == set()
    late = chunk(0, [7, 8])
    assert edge.deliver(late) is False  # the original's reply is now stale
    assert (edge.counters.stale, late.discarded) == (2, 2)
    assert edge.run(2) == [5, 6]
