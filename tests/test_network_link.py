"""Links: serialization, ordering, outage gates, loss and retransmission, mahimahi."""

from __future__ import annotations

from itertools import pairwise
from pathlib import Path

import numpy as np
import pytest

from spo_des.network import (
    DelayConfig,
    Link,
    LinkConfig,
    LinkStats,
    LossConfig,
    OutageSchedule,
    build_link,
)
from spo_des.network.loss import GilbertElliott

DATA = Path(__file__).parent / "data"
NO_OUTAGES = OutageSchedule()
CONSTANT_10MS = DelayConfig("constant", 10.0)


def link(
    cfg: LinkConfig,
    *,
    seed: int = 0,
    outages: OutageSchedule = NO_OUTAGES,
    direction: str = "uplink",
    mode: str = "buffer",
) -> Link:
    return build_link(
        cfg, np.random.default_rng(seed), outages, direction=direction, outage_mode=mode
    )


def test_serialization_delay_is_exact_and_back_to_back_packets_queue() -> None:
    cfg = LinkConfig(delay=CONSTANT_10MS, bandwidth_mbps=8.0, header_bytes=40)
    uplink = link(cfg)
    # 960 + 40 bytes at 8 Mbit/s take 1000 µs; the second and third wait for the first.
    deliveries = [uplink.transmit(t, 960) for t in (0, 0, 0, 5_000, 5_500)]
    assert deliveries == [11_000, 12_000, 13_000, 16_000, 17_000]
    assert uplink.stats == LinkStats(sent=5, delivered=5, bytes_sent=5_000)


def test_set_bandwidth_and_set_delay_apply_to_packets_sent_from_their_time() -> None:
    uplink = link(LinkConfig(delay=CONSTANT_10MS, bandwidth_mbps=8.0, header_bytes=0))
    uplink.set_bandwidth(100_000, 16.0)
    uplink.set_delay(200_000, 25.0)
    sends = (99_999, 100_000, 199_999, 200_000)
    # 1000 µs at 8 Mbit/s; 500 µs at 16 (after queueing behind the first); then 25 ms.
    assert [uplink.transmit(t, 1_000) for t in sends] == [110_999, 111_499, 210_499, 225_999]


def jittery(ordering: str) -> list[int | None]:
    cfg = LinkConfig(delay=DelayConfig("uniform", 50.0, 45.0), ordering=ordering)
    uplink = link(cfg, seed=11)
    return [uplink.transmit(t, 100) for t in range(0, 3_000_000, 1_000)]


def test_fifo_never_reorders_and_waits_behind_earlier_packets() -> None:
    fifo, free = jittery("fifo"), jittery("none")
    assert None not in fifo
    assert all(a <= b for a, b in pairwise(fifo))  # type: ignore[operator]
    # Same draws; in-order delivery is exactly the running maximum (head-of-line wait).
    assert fifo == np.maximum.accumulate(np.array(free)).tolist()


def test_none_ordering_reorders_under_big_jitter() -> None:
    free = np.array(jittery("none"))
    assert np.sum(np.diff(free) < 0) > 500


def test_buffer_outage_on_uplink_holds_packets_that_depart_during_it() -> None:
    outages = OutageSchedule([(100_000, 200_000)])
    uplink = link(LinkConfig(delay=CONSTANT_10MS), outages=outages)
    sends = (50_000, 95_000, 150_000, 199_999, 200_000, 250_000)
    assert [uplink.transmit(t, 100) for t in sends] == [
        60_000, 105_000, 210_000, 210_000, 210_000, 260_000,
    ]  # fmt: skip


def test_buffer_outage_on_downlink_holds_packets_that_arrive_during_it() -> None:
    outages = OutageSchedule([(100_000, 200_000)])
    downlink = link(LinkConfig(delay=CONSTANT_10MS), outages=outages, direction="downlink")
    sends = (50_000, 95_000, 150_000, 195_000, 250_000)
    assert [downlink.transmit(t, 100) for t in sends] == [
        60_000, 200_000, 200_000, 205_000, 260_000,
    ]  # fmt: skip


def test_drop_outage_loses_packets_and_reliable_transport_resends_after_rto() -> None:
    outages = OutageSchedule([(100_000, 200_000)])
    unreliable = LinkConfig(delay=CONSTANT_10MS, transport="unreliable")
    uplink = link(unreliable, outages=outages, mode="drop")
    assert [uplink.transmit(t, 100) for t in (50_000, 150_000, 250_000)] == [60_000, None, 260_000]
    assert uplink.stats == LinkStats(sent=3, delivered=2, dropped=1, bytes_sent=420)
    reliable = link(LinkConfig(delay=CONSTANT_10MS, rto_ms=80), outages=outages, mode="drop")
    # 120 ms: dropped; 200 ms: the gap has ended, the resend gets through.
    assert reliable.transmit(120_000, 100) == 210_000
    assert reliable.stats.retransmissions == 1
    downlink = link(unreliable, outages=outages, mode="drop", direction="downlink")
    assert [downlink.transmit(t, 100) for t in (95_000, 195_000)] == [None, 205_000]


def one_loss_then_clear() -> LossConfig:
    """Gilbert–Elliott that loses the first attempt (Good, 1-k = 1) then moves to a Bad
    state it never leaves and that never loses (r = 0, 1-h = 0)."""
    return LossConfig("gemodel", p=1.0, r=0.0, one_minus_h=0.0, one_minus_k=1.0)


def test_retransmission_adds_exactly_one_rto_and_blocks_later_packets_in_fifo() -> None:
    cfg = LinkConfig(delay=CONSTANT_10MS, loss=one_loss_then_clear(), rto_ms=200.0)
    uplink = link(cfg)
    assert uplink.transmit(0, 100) == 210_000
    assert uplink.transmit(1_000, 100) == 210_000  # in order: waits for the resent one
    assert uplink.transmit(300_000, 100) == 310_000
    assert uplink.stats == LinkStats(
        sent=3, delivered=3, dropped=0, retransmissions=1, bytes_sent=4 * 140
    )


def test_unreliable_transport_drops_a_lost_packet() -> None:
    cfg = LinkConfig(delay=CONSTANT_10MS, loss=one_loss_then_clear(), transport="unreliable")
    uplink = link(cfg)
    assert [uplink.transmit(0, 100), uplink.transmit(1_000, 100)] == [None, 11_000]
    assert uplink.stats.dropped == 1


def test_retransmission_fills_the_queue_gap_before_it() -> None:
    """A resend booked 200 ms ahead must not make later packets queue behind it."""
    cfg = LinkConfig(
        delay=CONSTANT_10MS,
        loss=one_loss_then_clear(),
        bandwidth_mbps=8.0,
        header_bytes=0,
        ordering="none",
    )
    uplink = link(cfg)
    assert uplink.transmit(0, 1_000) == 211_000  # lost, resent at 200 ms, 1 ms on the wire
    assert uplink.transmit(1_000, 1_000) == 12_000
    assert uplink.transmit(199_500, 1_000) == 212_000  # overlaps the resend: waits for it


def test_random_loss_rate_matches_p() -> None:
    cfg = LinkConfig(loss=LossConfig("random", 0.05), transport="unreliable")
    uplink = link(cfg, seed=3)
    for t in range(100_000):
        uplink.transmit(t, 10)
    assert uplink.stats.dropped / uplink.stats.sent == pytest.approx(0.05, abs=0.003)


def test_gilbert_elliott_long_run_loss_rate_is_the_stationary_one() -> None:
    cfg = LossConfig("gemodel", p=0.01, r=0.1, one_minus_h=0.7, one_minus_k=0.001)
    chain = GilbertElliott(cfg, np.random.default_rng(5))
    rate = np.mean([chain.lost() for _ in range(400_000)])
    expected = (10 / 11) * 0.001 + (1 / 11) * 0.7
    assert chain.stationary_loss_rate() == pytest.approx(expected, rel=1e-12)
    assert rate == pytest.approx(expected, abs=0.003)


def test_gilbert_elliott_losses_come_in_bursts() -> None:
    cfg = LossConfig("gemodel", p=0.01, r=0.1, one_minus_h=1.0, one_minus_k=0.0)
    chain = GilbertElliott(cfg, np.random.default_rng(6))
    lost = np.array([chain.lost() for _ in range(200_000)])
    # With 1-h = 1 and 1-k = 0 a loss run is a Bad sojourn: mean length 1/r = 10.
    runs = np.diff(np.flatnonzero(np.diff(np.r_[0, lost.astype(int), 0])))[::2]
    assert runs.mean() == pytest.approx(10.0, rel=0.1)


def trace_link() -> Link:
    cfg = LinkConfig(trace_file=str(DATA / "network_trace.mahi"), header_bytes=40)
    return link(cfg)


def test_trace_opportunities_deliver_full_packets_and_loop() -> None:
    # Opportunities at 2, 2, 5, 10 ms, then every 10 ms again: 12, 12, 15, 20, …
    uplink = trace_link()
    deliveries = [uplink.transmit(0, 1_460) for _ in range(8)]
    assert deliveries == [2_000, 2_000, 5_000, 10_000, 12_000, 12_000, 15_000, 20_000]


def test_small_packets_share_one_opportunity_and_unused_ones_are_wasted() -> None:
    uplink = trace_link()
    # 500-byte packets: three per opportunity, six in the two at 2 ms, then the one at 5 ms.
    first = [uplink.transmit(0, 460) for _ in range(7)]
    assert first == [2_000] * 6 + [5_000]
    # Nothing waits at 12 ms and 15 ms; a packet sent at 16 ms takes the one at 20 ms.
    assert uplink.transmit(16_000, 460) == 20_000
    assert uplink.transmit(20_000, 460) == 20_000
    assert uplink.transmit(20_001, 460) == 22_000


def test_trace_throughput_is_the_traces_mean_rate() -> None:
    uplink = trace_link()
    last = max(uplink.transmit(0, 1_460) or 0 for _ in range(2_000))
    # 4 opportunities × 1500 B per 10 ms = 4.8 Mbit/s; 2000 packets end at 500 periods.
    assert last == 5_000_000
    assert 2_000 * 1_500 * 8 / last == pytest.approx(4.8)


def test_same_seed_same_deliveries() -> None:
    cfg = LinkConfig(
        delay=DelayConfig("paretonormal", 40.0, 8.0, 0.3),
        loss=LossConfig("gemodel", 0.02, 0.2, 0.5, 0.01),
        bandwidth_mbps=20.0,
    )
    runs = [[link(cfg, seed=s).transmit(t, 500) for t in range(0, 200_000, 500)] for s in (1, 1, 2)]
    assert runs[0] == runs[1]
    assert runs[0] != runs[2]


def test_both_links_see_an_outage_added_to_their_shared_schedule() -> None:
    outages = OutageSchedule()
    cfg = LinkConfig(delay=CONSTANT_10MS)
    uplink, downlink = link(cfg, outages=outages), link(cfg, outages=outages, direction="downlink")
    outages.add(100_000, 50_000)
    assert uplink.transmit(120_000, 10) == 160_000
    assert downlink.transmit(130_000, 10) == 150_000
