"""The edge's hold collaborators on their own: the hold watch and the rest anchor.

Each is the real class the edge is handed, driven tick by tick on a real verifier and
cache; whole episodes with them on are tests/test_rest_anchor.py and test_detection.py.
"""

from __future__ import annotations

import numpy as np
import pytest

from spo_des.core.messages import Chunk
from spo_des.sim.cache import EdgeCache
from spo_des.sim.holds import REST_HOLDS, WATCH_HOLDS, HoldWatch, RestAnchor, Seen
from spo_des.sim.verifier import Verifier
from spo_des.strategies import Decision, RequestSpec


def _watch() -> HoldWatch:
    return HoldWatch(Verifier(np.ones(2), 1.0, {"x": slice(0, 2)}))


def test_the_hold_watch_raises_one_alarm_per_push_and_rearms_once_the_world_rests():
    watch = _watch()
    at = np.array
    held = WATCH_HOLDS
    assert watch.observe(at([9.0, 0.0]), held - 1) is Seen.NOTHING  # no rest hold yet
    assert watch.observe(at([0.0, 0.0]), held) is Seen.NOTHING  # the reference
    assert watch.observe(at([0.5, 0.0]), held) is Seen.NOTHING  # inside the tube
    assert watch.observe(at([3.0, 0.0]), held) is Seen.ALARM  # a push
    assert watch.observe(at([5.0, 0.0]), held) is Seen.MOVING  # still sliding
    assert watch.observe(at([5.2, 0.0]), held) is Seen.NOTHING  # at rest: armed again
    assert watch.observe(at([5.4, 0.0]), held) is Seen.NOTHING  # against 5.2, inside
    assert watch.observe(at([6.5, 0.0]), held) is Seen.ALARM  # 1.3 from the new reference


def test_leaving_the_hold_forgets_the_reference():
    watch = _watch()
    watch.observe(np.zeros(2), WATCH_HOLDS)
    assert watch.observe(np.array([4.0, 0.0]), 0) is Seen.NOTHING  # an executed tick
    assert watch.observe(np.array([4.0, 0.0]), WATCH_HOLDS) is Seen.NOTHING  # new reference
    assert watch.observe(np.array([4.1, 0.0]), WATCH_HOLDS) is Seen.NOTHING


def _anchor(after: int) -> tuple[RestAnchor, EdgeCache]:
    cache = EdgeCache()
    cache.load(Chunk(0, 0, np.zeros((3, 2)), np.zeros((3, 2))))
    return RestAnchor(after, cache), cache


def test_the_rest_anchor_anchors_the_nth_refuted_rest_in_a_row():
    anchor, cache = _anchor(after=2)
    miss = Decision(error=5.0, miss=True, request=RequestSpec(2, from_hold=True))
    assert not anchor.checks_rest(REST_HOLDS - 1)  # not rested long enough
    assert anchor.checks_rest(REST_HOLDS)
    assert anchor.anchored(True, miss) is False  # the first refuted rest
    assert anchor.anchored(True, miss) is True  # the second in a row
    hit = Decision(entry=cache.pop(), error=0.0)
    assert anchor.anchored(False, hit) is False  # an executed action resets the count
    assert anchor.anchored(True, miss) is False
    assert not anchor.checks_rest(REST_HOLDS)  # the next entry is no chunk's first


def test_a_rest_anchor_needs_at_least_one_refuted_rest():
    with pytest.raises(ValueError, match="after ≥ 1"):
        RestAnchor(0, EdgeCache())
