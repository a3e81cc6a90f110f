"""Closed-form counts of ticks and idle time with constant delays (real PyBullet episodes).

Derivation. Let Δt be the control interval and L = d_up + d_down + service the time
from a request (sent at a tick) to its reply's delivery. A reply delivered at or before
a tick is seen by that tick, so a request sent at tick n is usable at tick n + c with
c = ⌈L / Δt⌉; the robot holds at ticks n … n+c−1.

* blocking: the action runs at tick n+c; the next request goes with the next observation
  at tick n+c+1. One action costs c+1 ticks of which c hold, so M executed steps take
  ticks = M·(c+1), idle = M·c ticks.
* nftc (K steps per chunk, every action a hit): the chunk runs at ticks n+c … n+c+K−1;
  at tick n+c+K the cache is empty and the next request is sent. A chunk costs c+K ticks
  of which c hold, so M = m·K steps take ticks = m·(c+K), idle = m·c ticks.

The episode ends at the tick where exec_steps reaches max_steps (M), before the task can
succeed (the expert needs far more than M steps), and the ε-tube is set wide so that no
drift-free action can miss.
"""

import math

import pytest
from helpers import run, scenario

DT_MS = 20.0


def _document(up_ms: float, down_ms: float, base_ms: float, per_step_ms: float) -> dict:
    return {
        "task": "stack_blocks",
        "control": {"rate_hz": 50, "max_steps": 20, "time_limit_s": 30},
        "network": {"uplink": f"delay {up_ms}ms", "downlink": f"delay {down_ms}ms"},
        "cloud": {"base_ms": base_ms, "per_step_ms": per_step_ms},
        "edge": {"epsilon_base": 1e9},
        "strategies": {"blocking": {}, "nftc": {"k": 10}, "t1sc": {}},
        "replicates": 1,
    }


CASES = [  # (up, down, base, per_step): L not a multiple of Δt in all but the first
    (30.0, 30.0, 0.0, 0.0),
    (25.0, 25.0, 0.0, 0.0),
    (30.0, 45.0, 10.0, 1.0),
]


@pytest.mark.parametrize(("up", "down", "base", "per_step"), CASES)
def test_blocking_ticks_and_idle(up, down, base, per_step):
    result = run(scenario(_document(up, down, base, per_step)), "blocking")
    c = math.ceil((up + down + base + per_step * 1) / DT_MS)
    m = 20
    assert result.row["exec_steps"] == m
    assert result.row["ticks"] == m * (c + 1)
    assert result.row["idle_s"] == pytest.approx(m * c * DT_MS / 1000)
    assert result.row["end_reason"] == "max_steps"


@pytest.mark.parametrize(("up", "down", "base", "per_step"), CASES)
def test_nftc_ticks_and_idle(up, down, base, per_step):
    result = run(scenario(_document(up, down, base, per_step)), "nftc")
    k, m_chunks = 10, 2
    c = math.ceil((up + down + base + per_step * k) / DT_MS)
    assert result.row["exec_steps"] == k * m_chunks
    assert result.row["ticks"] == m_chunks * (c + k)
    assert result.row["idle_s"] == pytest.approx(m_chunks * c * DT_MS / 1000)
    assert result.row["requests"] == m_chunks
    assert result.row["pred_generated"] == k * m_chunks
    assert result.row["pred_discarded"] == 0


def test_t1sc_pays_one_round_trip_per_action_like_blocking():
    # T1-SC requests at the tick its cache runs dry (the tick after the action), so
    # with K=1 its cycle is c+1 ticks, the same as blocking's.
    up, down = 30.0, 30.0
    result = run(scenario(_document(up, down, 0.0, 0.0)), "t1sc")
    c = math.ceil((up + down) / DT_MS)
    assert result.row["ticks"] == 20 * (c + 1)
    assert result.row["hit_rate"] == pytest.approx(20 / 40)  # 20 hits, 20 empty requests
