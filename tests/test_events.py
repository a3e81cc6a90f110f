"""Scripted events change the episode exactly when and how the scenario says."""

import numpy as np
import pytest
from helpers import run, scenario


def _document(events, strategies=None):
    return {
        "task": "stack_blocks",
        "control": {"rate_hz": 50, "max_steps": 60, "time_limit_s": 20},
        "network": {"uplink": "delay 30ms", "downlink": "delay 30ms"},
        "cloud": {"base_ms": 0.0, "per_step_ms": 0.0},
        "edge": {"epsilon_base": 1e9},
        "strategies": strategies or {"blocking": {}},
        "events": events,
        "replicates": 1,
    }


def _ticks(result):
    return result.ticks.to_pandas()


def test_scripted_outage_is_flagged_for_exactly_its_window_and_holds_the_robot():
    result = run(scenario(_document([{"at_s": 0.5, "kind": "outage", "duration_ms": 300}])),
                 "blocking")  # fmt: skip
    ticks = _ticks(result)
    inside = (ticks.t_s >= 0.5 - 1e-9) & (ticks.t_s < 0.8 - 1e-9)
    assert list(ticks.outage) == list(inside)
    # No reply can reach the robot while the radio is down (buffered, released at 0.8 s).
    assert not ticks[inside & (ticks.t_s > 0.5 + 0.06)].executed.any()


def test_link_delay_step_changes_the_round_trip_of_later_requests():
    events = [{"at_s": 1.0, "kind": "link_delay", "link": "both", "delay_ms": 50}]
    ticks = _ticks(run(scenario(_document(events)), "blocking"))
    executed = ticks[ticks.executed]
    sent_at = executed.t_s - executed.staleness_ms / 1000
    # Before: 30+30 ms → usable 3 ticks later (60 ms); after: 50+50 ms → 5 ticks (100 ms).
    assert set(executed[sent_at < 1.0].staleness_ms.round(6)) == {60.0}
    assert set(executed[sent_at >= 1.0].staleness_ms.round(6)) == {100.0}


def test_cloud_speed_change_scales_service_times_from_then_on():
    document = _document([{"at_s": 1.0, "kind": "cloud_speed", "factor": 3.0}])
    document["cloud"] = {"base_ms": 10.0, "per_step_ms": 0.0}
    ticks = _ticks(run(scenario(document), "blocking"))
    executed = ticks[ticks.executed]
    sent_at = executed.t_s - executed.staleness_ms / 1000
    # 60 ms + 10 ms service → 80 ms (4 ticks); then 60 + 30 ms → 100 ms (5 ticks). The
    # request sent at 0.98 s arrives at 1.01 s and is served at the new speed.
    assert set(executed[sent_at < 0.97].staleness_ms.round(6)) == {80.0}
    assert set(executed[sent_at >= 0.97].staleness_ms.round(6)) == {100.0}


def test_push_on_the_block_changes_the_world_from_the_next_tick_on():
    strategies = {"nftc": {"k": 10}}
    calm = _ticks(run(scenario(_document([], strategies)), "nftc"))
    push = [{"at_s": 0.3, "kind": "push", "target": "block", "impulse_ns": [0.02, 0.0, 0.0]}]
    pushed = _ticks(run(scenario(_document(push, strategies)), "nftc"))
    differs = ~np.isclose(calm.e_t.fillna(-1), pushed.e_t.fillna(-1), rtol=0, atol=1e-12)
    first = int(np.argmax(differs))
    assert differs.any()
    assert calm.t_s[first] == pytest.approx(0.32)  # the push acts in the 0.30 s tick's step
