"""async_threshold and temporal_ensemble on scripted deliveries: exact action sequences."""

import math

import numpy as np
import pytest
import simpy
from strategy_harness import ScriptedEdge, chunk, shape

from spo_des.core.messages import Request
from spo_des.network.path import Collect
from spo_des.sim.cloud import CloudServer, InferenceCost
from spo_des.strategies.ensemble import ensemble_weights
from spo_des.strategies.frozen_prefix import FrozenPrefixParams, soft_mask
from spo_des.strategies.params import ParamError

ASYNC = {"actions_per_chunk": 4, "chunk_size_threshold": 0.5, "aggregate": "weighted_average"}


def _async_with_overlap(aggregate: str) -> tuple[ScriptedEdge, list]:
    edge = ScriptedEdge("async_threshold", {**ASYNC, "aggregate": aggregate})
    assert edge.run(2) == [None, None]  # empty queue: an observation each tick
    edge.deliver(chunk(0, [10, 11, 12, 13], label=0))  # timesteps 0..3
    head = edge.run(2)  # tick 3 leaves 2 of 4 queued: 0.5 ≤ threshold → send, label 1
    edge.deliver(chunk(2, [20, 21, 22, 23], label=1))  # timesteps 1..4; 1 already ran
    return edge, head + edge.run(4)


def test_async_sends_while_the_queue_is_below_threshold_and_marks_must_go_once():
    edge, _ = _async_with_overlap("weighted_average")
    ticks = [tick for tick, _ in edge.sent]
    assert ticks[:3] == [0, 1, 3]
    must_go = [not d.request.replaceable for _, d in edge.sent]
    assert must_go[:3] == [True, False, False]
    assert [d.request.label for _, d in edge.sent][:3] == [0, 0, 1]
    assert shape(edge.sent[0][1].request) == (4, True, True)  # sent while holding


@pytest.mark.parametrize(
    ("aggregate", "merged"),
    [
        ("weighted_average", [0.3 * 12 + 0.7 * 21, 0.3 * 13 + 0.7 * 22]),
        ("latest_only", [21, 22]),
        ("average", [16.5, 17.5]),
        ("conservative", [0.7 * 12 + 0.3 * 21, 0.7 * 13 + 0.3 * 22]),
    ],
)
def test_async_aggregates_two_overlapping_chunks(aggregate, merged):
    edge, actions = _async_with_overlap(aggregate)
    assert actions == pytest.approx([10, 11, *merged, 23, None])
    assert edge.counters.superseded == 1  # timestep 1 of the second chunk had run
    assert edge.counters.merged == 2  # the first chunk's timesteps 2 and 3


def test_ensemble_weights_are_normalised_exponentials_oldest_first():
    weights = ensemble_weights(3, 0.01)
    expected = np.exp(-0.01 * np.arange(3))
    assert weights == pytest.approx(expected / expected.sum())
    assert weights[0] > weights[1] > weights[2]


def test_temporal_ensemble_averages_every_prediction_for_the_tick():
    edge = ScriptedEdge("temporal_ensemble", {"k": 3, "m": 0.5})
    assert edge.run(1) == [None]
    edge.deliver(chunk(0, [10, 11, 12], label=0))  # ticks 0..2; tick 0 has passed
    assert edge.run(1) == [11]
    edge.deliver(chunk(1, [20, 21, 22], label=1))  # ticks 1..3; tick 1 has passed
    w_old, w_new = 1 / (1 + math.exp(-0.5)), math.exp(-0.5) / (1 + math.exp(-0.5))
    assert edge.run(3) == pytest.approx([w_old * 12 + w_new * 21, 22, None])
    assert [tick for tick, _ in edge.sent] == [0, 1, 2, 3, 4]  # a request every tick
    assert (edge.counters.superseded, edge.counters.merged) == (2, 1)


class _Integrator:
    def step(self, states, actions):
        return states + actions

    def act(self, states):
        return np.ones_like(states)


def test_cloud_keeps_only_a_robots_latest_replaceable_request():
    env = simpy.Environment()
    served = Collect()
    model = _Integrator()
    cloud = CloudServer(
        env,
        servers=1,
        cost=InferenceCost(10.0, 0.0),
        rng=np.random.default_rng(0),
        policy=model,
        world_model=model,
        hold_action=np.zeros_like,
        predict_last=False,
    )
    cloud.out = served
    for request_id, replaceable in [(0, False), (1, True), (2, False), (3, True)]:
        request = Request(request_id, 0, np.zeros(2), 1, False)
        request.replaceable = replaceable
        cloud.put(request)
    env.run()
    # 3 takes 1's place in the queue; the must-go 2 is never replaced
    assert [(c.request_id, c.done_us) for c in served.received] == [
        (0, 10_000),
        (3, 20_000),
        (2, 30_000),
    ]
    assert cloud.replaced == 1
    assert cloud.queue_delays_us == [0, 10_000, 20_000]


def test_frozen_prefix_blend_requests_every_s_steps_from_the_previous_request():
    """RTC's period: s executed steps counted from the previous request, not from the
    reply's arrival; the reply's first d steps are frozen, the rest to H − s blended."""
    edge = ScriptedEdge("frozen_prefix_blend", {"k": 6, "s": 2, "d": "auto"})
    assert edge.run(2) == [None, None]
    edge.deliver(chunk(0, [10, 11, 12, 13, 14, 15]), rtt_ticks=2)  # ticks 2..7
    assert edge.run(2) == [10, 11]
    decision = edge.step()  # tick 4: two steps ran since the request → request
    assert float(decision.entry.action[0]) == 12
    assert edge.sent[-1][0] == 4 and decision.request.start_tick == 4
    assert edge.run(1) == [13]
    # the reply to tick 4's request, after 2 ticks: d = 2, for ticks 4..9
    edge.deliver(chunk(1, [20, 21, 22, 23, 24, 25], obs_tick=4), rtt_ticks=2)
    w2 = (2 / 3) * (math.exp(2 / 3) - 1) / (math.e - 1)  # c_i = (H − s − i)/(H − s − d + 1)
    w3 = (1 / 3) * (math.exp(1 / 3) - 1) / (math.e - 1)
    expected = [w2 * 14 + (1 - w2) * 22, w3 * 15 + (1 - w3) * 23, 24, 25]
    assert edge.run(4) == pytest.approx(expected)
    # the two ticks of the frozen prefix had passed; 14 and 15 were replaced by the blend
    assert edge.counters.superseded == 4
    # tick 6: s = 2 steps (ticks 4, 5) since the request at 4; then none while in flight
    assert [tick for tick, _ in edge.sent] == [0, 4, 6]


def test_frozen_prefix_caps_the_prefix_at_h_minus_s():
    """The reference's weights (get_prefix_weights, "exp"): with start 2, end 6 of 10 the
    linear ramp is 1 1 4/5 3/5 2/5 1/5 0 0 0 0; a prefix longer than H − s is cut there."""
    ramp = np.array([1, 1, 4 / 5, 3 / 5, 2 / 5, 1 / 5, 0, 0, 0, 0])
    assert soft_mask(10, 4, 2) == pytest.approx(ramp * np.expm1(ramp) / (math.e - 1))
    assert list(soft_mask(10, 6, 7)) == [1, 1, 1, 1, 0, 0, 0, 0, 0, 0]


def test_frozen_prefix_delay_is_the_largest_recent_round_trip():
    edge = ScriptedEdge("frozen_prefix_blend", {"k": 8, "s": 4, "delay_window": 2})
    strategy = edge.strategy
    assert strategy.delay_ticks() == 0  # no reply yet
    for rtt_ticks in (3.5, 2.0, 1.0):
        edge.deliver(chunk(99, [0.0]), rtt_ticks=rtt_ticks)  # stale, still a sample
    assert strategy.delay_ticks() == 2  # max of the last two round trips (2, 1) in ticks
    with pytest.raises(ParamError, match="d ≤ s"):
        FrozenPrefixParams(k=8, s=2, d=3)
