"""Invariants under random networks, outages and strategy parameters (hypothesis).

Link level: a packet is never delivered before it was sent, FIFO links deliver in
send order, every packet is delivered or dropped. Episode level (30 executed steps
at most): generated = executed + discarded predictions, idle + executed = ticks, K
within its bounds, no verified action outside the ε-tube, no action before the
cloud could have answered.
"""

from __future__ import annotations

import numpy as np
import pytest
from helpers import scenario
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from spo_des.core.seeding import episode_streams
from spo_des.core.units import s_to_us
from spo_des.network import OutageSchedule, build_link
from spo_des.study.calibrate import Calibrator, settle
from spo_des.study.episode import EpisodeKey, run_episode
from spo_des.study.resources import EpisodeResources

BASE_MS = 10.0  # cloud service time is base + per_step·K, no spread
VERIFIED = ("t1sc", "nftc", "spo")


@st.composite
def networks(draw: st.DrawFn) -> dict:
    link = {
        "delay": {
            "distribution": draw(st.sampled_from(["uniform", "normal", "pareto"])),
            "mean_ms": draw(st.floats(0, 150)),
            "jitter_ms": draw(st.floats(0, 40)),
            "correlation": draw(st.floats(0, 0.9)),
        },
        "loss": {"model": "random", "p": draw(st.floats(0, 0.05))},
        "ordering": draw(st.sampled_from(["fifo", "none"])),
        "transport": draw(st.sampled_from(["reliable", "unreliable"])),
    }
    if draw(st.booleans()):
        link["bandwidth_mbps"] = draw(st.floats(0.5, 100))
    return link


@st.composite
def outages(draw: st.DrawFn) -> dict:
    duration = {"distribution": "uniform", "low_ms": draw(st.floats(5, 100))}
    duration["high_ms"] = duration["low_ms"] + draw(st.floats(0, 300))
    source = {"kind": "poisson", "rate_hz": draw(st.floats(0.1, 4)), "duration": duration}
    return {"mode": draw(st.sampled_from(["buffer", "drop"])), "sources": [source]}


@st.composite
def strategies(draw: st.DrawFn) -> tuple[str, dict]:
    kind = draw(st.sampled_from(["blocking", "t1sc", "nftc", "spo", "open_loop_chunk"]))
    if kind in ("nftc", "open_loop_chunk"):
        return kind, {"k": draw(st.integers(1, 12))}
    if kind == "spo":
        k_min = draw(st.integers(1, 5))
        return kind, {
            "k_min": k_min,
            "k_max": k_min + draw(st.integers(0, 8)),
            "beta": draw(st.integers(1, 3)),
        }
    return kind, {}


def _document(
    uplink: dict, downlink: dict, outage: dict, kind: str, params: dict, epsilon: float
) -> dict:
    return {
        "task": "stack_blocks",
        "control": {"max_steps": 30, "time_limit_s": 20},
        "network": {"uplink": uplink, "downlink": downlink},
        "outages": outage,
        "cloud": {"base_ms": BASE_MS, "per_step_ms": 2.0},
        "edge": {"epsilon_base": epsilon, "calibration": {"episodes": 1}},
        "drift": {"actuation_noise_rad_s": 0.01},
        "strategies": {kind: params},
        "replicates": 1,
    }


@pytest.fixture(scope="module")
def resources():
    with EpisodeResources() as shared:
        yield shared


@pytest.fixture(scope="module")
def weights():
    uplink = {"delay": {"mean_ms": 20}}
    base = _document(uplink, uplink, {"sources": []}, "spo", {}, 1.0)
    return Calibrator()(scenario(base)).weights  # each example's ε around them: ``settle``


@settings(max_examples=60, deadline=None)
@given(link=networks(), outage=outages(), seed=st.integers(0, 2**16),
       gaps_us=st.lists(st.integers(0, 30_000), min_size=1, max_size=60),
       direction=st.sampled_from(["uplink", "downlink"]))  # fmt: skip
def test_links_never_deliver_early_and_fifo_links_keep_send_order(
    link, outage, seed, gaps_us, direction
):
    scn = scenario(_document(link, link, outage, "blocking", {}, 1.0))
    streams = episode_streams(seed, 0, 0)
    schedule = OutageSchedule.generate(scn.outages, streams["outages"], s_to_us(5.0))
    cfg = getattr(scn.network, direction)
    built = build_link(
        cfg, streams[direction], schedule, direction=direction, outage_mode=scn.outages.mode
    )
    sends = np.cumsum(gaps_us).tolist()
    deliveries = [(send, built.transmit(send, 200)) for send in sends]
    arrived = [(send, at) for send, at in deliveries if at is not None]
    assert all(at >= send for send, at in arrived)
    if cfg.ordering == "fifo":
        times = [at for _, at in arrived]
        assert times == sorted(times)
    stats = built.stats
    assert (stats.sent, stats.delivered + stats.dropped) == (len(sends), len(sends))
    assert stats.delivered == len(arrived)
    if cfg.transport == "reliable":
        assert len(arrived) == len(sends)  # a reliable transport retransmits until through


@settings(
    max_examples=30, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture]
)
@given(uplink=networks(), downlink=networks(), outage=outages(), strategy=strategies(),
       epsilon=st.floats(0.5, 40), replicate=st.integers(0, 1000))  # fmt: skip
def test_episode_invariants_hold_on_random_networks(
    resources, weights, uplink, downlink, outage, strategy, epsilon, replicate
):
    kind, params = strategy
    scn = scenario(_document(uplink, downlink, outage, kind, params, epsilon))
    tube = settle(scn, weights)
    result = run_episode(scn, EpisodeKey(0, "", kind, kind, replicate), tube, resources)
    row, ticks = result.row, result.ticks.to_pandas()
    # every predicted step is accounted for; only verified or unverified cached ones run
    assert row["pred_generated"] == row["pred_executed"] + row["pred_discarded"]
    assert row["pred_executed"] == row["exec_steps"] <= 30
    # idle + executed = ticks, and the trace has one row per tick
    assert list(ticks.tick) == list(range(row["ticks"]))
    assert int(ticks.executed.sum()) == row["exec_steps"]
    assert (~ticks.executed).sum() * 0.02 == pytest.approx(row["idle_s"])
    # K within bounds
    if kind == "spo":
        assert ticks.horizon_k.between(params["k_min"], params["k_max"]).all()
    elif kind in ("nftc", "open_loop_chunk"):
        assert (ticks.horizon_k == params["k"]).all()
    # the ε-tube: a verified strategy never runs an action whose precondition failed
    if kind in VERIFIED:
        assert (ticks[ticks.executed].e_t <= epsilon).all()
    # causality: an action runs no sooner than the cloud could have computed it
    executed = ticks[ticks.executed]
    assert (executed.staleness_ms >= BASE_MS).all()
    assert np.isnan(ticks[~ticks.executed].staleness_ms).all()
