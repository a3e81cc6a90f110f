"""async_threshold and temporal_ensemble on scripted deliveries: exact action sequences."""

import math
from typing import Any

import numpy as np
import pytest
import simpy
from strategy_harness import TICK_US, ScriptedEdge, chunk, shape

from spo_des.core.messages import Pull, Request
from spo_des.network.path import Collect
from spo_des.sim.cloud import CloudServer, InferenceCost
from spo_des.strategies.ensemble import ensemble_weights
from spo_des.strategies.frozen_prefix import FrozenPrefixParams, soft_mask
from spo_des.strategies.params import ParamError

ASYNC = {"actions_per_chunk": 4, "chunk_size_threshold": 0.5, "aggregate": "weighted_average"}


def _async_with_overlap(aggregate: str) -> tuple[ScriptedEdge, list]:
    edge = ScriptedEdge("async_threshold", {**ASYNC, "aggregate": aggregate})
    assert edge.run(2) == [None, None]  # empty queue: an observation each tick
    edge.deliver(chunk(0, [10, 11, 12, 13], label=0))  # timesteps 0..3, nothing ran yet
    head = edge.run(2)  # runs 0, 1; tick 3 leaves 2 of 4 queued: 0.5 ≤ threshold → send
    edge.deliver(chunk(2, [20, 21, 22, 23], label=1))  # timesteps 1..4; 1 already ran
    return edge, head + edge.run(4)


def test_async_labels_each_observation_with_the_last_executed_timestep_and_must_goes_once():
    edge, _ = _async_with_overlap("weighted_average")
    ticks = [tick for tick, _ in edge.sent]
    assert ticks[:4] == [0, 1, 3, 4]  # tick 2 ran timestep 0 and left 3 of 4: no send
    sent = [d.request for _, d in edge.sent]
    assert [r.must_go for r in sent][:4] == [True, False, False, False]
    assert all(r.awaits_pull for r in sent)  # each waits for LeRobot's GetActions
    # max(latest_action, 0): 0 before anything ran, then the timestep this tick ran
    assert [r.label for r in sent][:4] == [0, 0, 1, 2]
    assert shape(sent[0]) == (4, True, True)  # sent while holding


def test_async_runs_the_second_action_first_after_an_empty_queue():
    """LeRobot labels the observation of an idle robot with the timestep it last ran, so
    the chunk's first action (for that timestep) is dropped and its second runs first."""
    edge = ScriptedEdge("async_threshold", ASYNC)
    assert edge.run(1) == [None]
    edge.deliver(chunk(0, [10, 11, 12, 13], label=0))
    assert edge.run(5) == [10, 11, 12, 13, None]  # the queue ran dry at tick 4
    dry = edge.requests[3]  # sent at tick 4 on the empty queue: must-go, labelled 3
    assert (dry.obs_time_us, dry.label, dry.must_go) == (4 * TICK_US, 3, True)
    assert not dict(edge.sent)[5].request.must_go  # one must-go per received chunk
    edge.deliver(chunk(3, [30, 31, 32, 33], label=3))  # timesteps 3..6; 3 already ran
    assert edge.run(4) == [31, 32, 33, None]
    assert edge.counters.superseded == 1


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


def test_async_rebuilds_the_queue_from_the_incoming_chunk():
    """A queued timestep the incoming chunk does not cover leaves the queue (LeRobot's
    ``_aggregate_action_queues`` builds a new queue from the incoming actions only)."""
    edge = ScriptedEdge("async_threshold", ASYNC)
    assert edge.run(2) == [None, None]
    edge.deliver(chunk(0, [10, 11, 12, 13], label=0))  # timesteps 0..3
    assert edge.run(1) == [10]
    edge.deliver(chunk(1, [20, 21], label=0))  # timesteps 0..1: 0 ran, 1 merges, 2 and 3 go
    assert edge.run(2) == pytest.approx([0.3 * 11 + 0.7 * 21, None])
    assert (edge.counters.superseded, edge.counters.merged) == (3, 1)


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


def _lerobot_server(script: list[tuple[int, Any]]) -> tuple[CloudServer, list[tuple[int, int]]]:
    """A real cloud (10 ms per chunk) fed ``script``'s messages at their µs; returns it and
    each chunk it sent as (label, done µs)."""
    env = simpy.Environment()
    served = Collect()
    model = _Integrator()
    cloud = CloudServer(
        env,
        servers=2,  # slots to spare: whatever waits, waits for the robot's pull
        cost=InferenceCost(10.0, 0.0),
        rng=np.random.default_rng(0),
        policy=model,
        world_model=model,
        hold_action=np.zeros_like,
        predict_last=False,
    )
    cloud.out = served

    def feed() -> Any:
        for at_us, message in script:
            yield env.timeout(at_us - int(env.now))
            cloud.put(message)

    env.process(feed())
    env.run()
    return cloud, [(c.label, c.done_us) for c in served.received]


def _observation(request_id: int, label: int, *, must_go: bool = False) -> Request:
    return Request(
        request_id, 0, np.zeros(2), 1, False, awaits_pull=True, must_go=must_go, label=label
    )


def test_lerobot_server_runs_one_inference_per_pull():
    """An observation waits for the robot's GetActions; a second one waits for the next
    pull, though a slot is free: one inference in flight per robot."""
    cloud, chunks = _lerobot_server([
        (0, _observation(0, 0, must_go=True)),
        (5_000, _observation(1, 1)),  # evicts nothing: 0 is still waiting for a pull
        (20_000, Pull(0, 0)),  # serves 1, the latest accepted observation
        (25_000, _observation(2, 2)),
        (60_000, Pull(0, 0)),  # the reply to 1 reached the edge: serves 2
        (90_000, Pull(0, 0)),  # waits: nothing to serve
        (95_000, _observation(3, 3)),  # served at once on arrival
    ])  # fmt: skip
    assert chunks == [(1, 30_000), (2, 70_000), (3, 105_000)]
    assert cloud.session(0).evicted == 1


def test_lerobot_server_evicts_the_waiting_observation_must_go_included():
    cloud, chunks = _lerobot_server([
        (0, Pull(0, 0)),
        (1_000, _observation(0, 0, must_go=True)),  # served: a pull was waiting
        (2_000, _observation(1, 1, must_go=True)),
        (3_000, _observation(2, 2)),  # evicts the must-go 1
        (20_000, Pull(0, 0)),
    ])  # fmt: skip
    assert chunks == [(0, 11_000), (2, 30_000)]
    assert cloud.session(0).evicted == 1


def test_lerobot_server_skips_an_observation_whose_timestep_was_predicted():
    """Before the first inference every observation is accepted; after it a non-must-go
    observation of a predicted timestep is skipped, a must-go one is not."""
    cloud, chunks = _lerobot_server([
        (0, _observation(0, 0)),
        (1_000, _observation(1, 0)),  # nothing processed yet: accepted, evicts 0
        (2_000, Pull(0, 0)),  # serves 1: timestep 0 is now predicted
        (20_000, _observation(2, 0)),  # skipped
        (21_000, Pull(0, 0)),  # waits
        (22_000, _observation(3, 0)),  # skipped
        (23_000, _observation(4, 0, must_go=True)),  # must-go: served
        (40_000, Pull(0, 0)),
        (41_000, _observation(5, 1)),  # a new timestep: served
    ])  # fmt: skip
    assert chunks == [(0, 12_000), (0, 33_000), (1, 51_000)]
    session = cloud.session(0)
    assert (session.filtered, session.evicted, session.predicted) == (2, 1, {0, 1})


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
