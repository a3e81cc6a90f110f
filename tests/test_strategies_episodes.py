"""The newer strategies on real short episodes: accounting closes, nothing runs undelivered."""

import itertools

import pytest
from helpers import run, scenario

DOCUMENT = {
    "task": "stack_blocks",
    "control": {"rate_hz": 50, "max_steps": 40, "time_limit_s": 4},
    "network": {"uplink": "delay 20ms 2ms", "downlink": "delay 20ms 2ms"},
    "cloud": {"base_ms": 2.0, "per_step_ms": 0.5},  # fast enough for a query every tick
    "edge": {"epsilon_base": 1e9},
    "strategies": {
        "async_threshold": {"actions_per_chunk": 8},
        "temporal_ensemble": {"k": 6},
        "frozen_prefix_blend": {"k": 8, "s": 4},
    },
    "replicates": 1,
}


@pytest.mark.parametrize("label", ["async_threshold", "temporal_ensemble", "frozen_prefix_blend"])
def test_every_predicted_step_is_executed_or_discarded(label):
    row = run(scenario(DOCUMENT), label).row
    assert row["exec_steps"] == 40 and row["end_reason"] == "max_steps"
    assert row["pred_generated"] == row["pred_executed"] + row["pred_discarded"]
    assert row["pred_executed"] == row["exec_steps"]
    assert row["idle_s"] < 0.5  # none of them stops at chunk boundaries (RTT ≈ 2-3 ticks)


def test_async_threshold_has_one_inference_in_flight_over_a_real_link():
    """LeRobot's client pulls a chunk (GetActions) at the start and when a reply arrives,
    so over the paper's link (each way 60-90 ms) replies come at least one round trip
    apart, one at a time, though the client sends an observation on most ticks."""
    document = {
        **DOCUMENT,
        "network": {"uplink": "delay 75ms 15ms", "downlink": "delay 75ms 15ms"},
        "strategies": {"async_threshold": {"actions_per_chunk": 8}},
    }
    result = run(scenario(document), "async_threshold")
    replies = result.ticks.column("replies_delivered").to_pylist()
    sent = sum(result.ticks.column("request_sent").to_pylist())
    at = [tick for tick, count in enumerate(replies) if count > 0]
    assert len(at) >= 2 and max(replies) == 1
    # a pull's round trip: ≥ 2 × 60 ms up and down, + 6 ms of service, at 20 ms a tick
    assert min(b - a for a, b in itertools.pairwise(at)) >= 6
    assert sent > 2 * len(at)  # the other observations were evicted or skipped
