"""The newer strategies on real short episodes: accounting closes, nothing runs undelivered."""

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
