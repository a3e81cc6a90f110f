"""Booking calendars of link capacity: exact delivery times, whatever the backlog.

The servers were rewritten to cost O(log n) per packet under backlog (they were
quadratic). ``GOLDEN`` holds the SHA-256 of each workload's delivery times as the
previous implementation computed them (recorded at commit c84a972, before the change),
so the rewrite is checked to give the same integers, not just similar ones.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from spo_des.network import (
    DelayConfig,
    Link,
    LinkConfig,
    LossConfig,
    OutageSchedule,
    build_link,
)
from spo_des.network.calendar import Calendar
from spo_des.network.files import read_mahimahi

DATA = Path(__file__).parent / "data"
SMALL_TRACE = DATA / "network_trace.mahi"  # opportunities at 2, 2, 5, 10 ms; period 10 ms
CONSTANT_10MS = DelayConfig("constant", 10.0)
BACKLOG = 2_500  # beyond the 1,024 booked opportunities at which the old code degraded


def synthetic_trace(path: Path, seed: int = 3, length_ms: int = 2_000) -> Path:
    """A bursty cellular-like trace: 0–6 opportunities per ms, with quiet stretches."""
    rng = np.random.default_rng(seed)
    stamps: list[int] = []
    for ms in range(1, length_ms + 1):
        quiet = (ms // 250) % 3 == 2
        stamps.extend([ms] * int(rng.poisson(0.3 if quiet else 2.5)))
    if not stamps or stamps[-1] != length_ms:
        stamps.append(length_ms)
    path.write_text("".join(f"{stamp}\n" for stamp in stamps))
    return path


def make_link(
    cfg: LinkConfig,
    *,
    outages: OutageSchedule | None = None,
    direction: str = "uplink",
    mode: str = "buffer",
    seed: int = 0,
) -> Link:
    schedule = outages if outages is not None else OutageSchedule()
    return build_link(
        cfg, np.random.default_rng(seed), schedule, direction=direction, outage_mode=mode
    )


def burst(link: Link, count: int = BACKLOG, at_us: int = 0) -> list[int | None]:
    return [link.transmit(at_us, 1_500) for _ in range(count)]


def paced(link: Link, gap_us: int, count: int = BACKLOG) -> list[int | None]:
    return [link.transmit(i * gap_us, 1_500) for i in range(count)]


def mixed(link: Link, seed: int, count: int = BACKLOG, mean_gap_us: float = 400.0) -> list:
    """Sizes from 1 byte to 9 kB, sends with exponential gaps and occasional bursts."""
    rng = np.random.default_rng(seed)
    t_us, out = 0, []
    for _ in range(count):
        t_us += 0 if rng.random() < 0.3 else int(rng.exponential(mean_gap_us))
        out.append(link.transmit(t_us, int(rng.integers(1, 9_000))))
    return out


def trace_cfg(trace: Path, **kwargs: Any) -> LinkConfig:
    return LinkConfig(**{"delay": CONSTANT_10MS, "trace_file": str(trace), **kwargs})


def rate_cfg(**kwargs: Any) -> LinkConfig:
    return LinkConfig(**{"delay": CONSTANT_10MS, "bandwidth_mbps": 8.0, **kwargs})


OUTAGES = [(30_000, 20_000), (400_000, 150_000), (1_900_000, 300_000)]
LOSSY = LossConfig("random", p=0.2)
JITTER = DelayConfig("uniform", 20.0, 15.0)


def switched(link: Link) -> list[int | None]:
    link.set_bandwidth(200_000, 2.0)
    link.set_bandwidth(600_000, 30.0)
    return mixed(link, seed=5)


def workloads(trace: Path) -> dict[str, Callable[[], list[int | None]]]:
    small = SMALL_TRACE
    return {
        "trace-burst": lambda: burst(make_link(trace_cfg(trace))),
        "trace-burst-small-loops": lambda: burst(make_link(trace_cfg(small))),
        "trace-burst-before-loop": lambda: burst(make_link(trace_cfg(trace)), at_us=1_990_000),
        "trace-paced-1ms": lambda: paced(make_link(trace_cfg(trace)), 1_000),
        "trace-paced-fast": lambda: paced(make_link(trace_cfg(trace)), 150),
        "trace-mixed": lambda: mixed(make_link(trace_cfg(trace)), seed=1),
        "trace-mixed-small": lambda: mixed(make_link(trace_cfg(small, header_bytes=0)), seed=2),
        "trace-lossy-reliable": lambda: mixed(
            make_link(trace_cfg(trace, loss=LOSSY, rto_ms=30.0)), seed=3
        ),
        "trace-lossy-burst": lambda: burst(make_link(trace_cfg(trace, loss=LOSSY, rto_ms=5.0))),
        "trace-lossy-unreliable": lambda: mixed(
            make_link(trace_cfg(trace, loss=LOSSY, transport="unreliable")), seed=4
        ),
        "trace-outage-uplink": lambda: mixed(
            make_link(trace_cfg(trace), outages=OutageSchedule(OUTAGES)), seed=6
        ),
        "trace-outage-drop": lambda: mixed(
            make_link(trace_cfg(trace, rto_ms=40.0), outages=OutageSchedule(OUTAGES), mode="drop"),
            seed=7,
        ),
        "trace-outage-downlink-jitter": lambda: mixed(
            make_link(
                trace_cfg(trace, delay=JITTER, ordering="none"),
                outages=OutageSchedule(OUTAGES),
                direction="downlink",
            ),
            seed=8,
        ),
        "trace-then-rate": lambda: switched(make_link(trace_cfg(trace))),
        "rate-burst": lambda: burst(make_link(rate_cfg())),
        "rate-paced": lambda: paced(make_link(rate_cfg()), 1_600),
        "rate-mixed": lambda: mixed(make_link(rate_cfg()), seed=9),
        "rate-lossy-reliable": lambda: mixed(make_link(rate_cfg(loss=LOSSY, rto_ms=30.0)), seed=10),
        "rate-outage-drop": lambda: mixed(
            make_link(rate_cfg(rto_ms=40.0), outages=OutageSchedule(OUTAGES), mode="drop"),
            seed=11,
        ),
        "rate-switched": lambda: switched(make_link(rate_cfg())),
    }


def digest(deliveries: list[int | None]) -> str:
    return hashlib.sha256(json.dumps(deliveries).encode()).hexdigest()


GOLDEN: dict[str, str] = {
    "trace-burst": "a2fbc91da891bff609c76115d75701f2c8b52fe3cc9365b9e2df953816b7b5fd",
    "trace-burst-small-loops": "5079608956cd1fcbbf18bc5d875449beb9e2167605298dbd57eb00b3564b8294",
    "trace-burst-before-loop": "a684c432f80b7a0e1733da27103391f0b1d849d07841aa641d220e43b1b2bcf4",
    "trace-paced-1ms": "0e9b1b9c54a9fb055c556633bdf85978bca45ce73e414ad9ee763198a652608b",
    "trace-paced-fast": "a2fbc91da891bff609c76115d75701f2c8b52fe3cc9365b9e2df953816b7b5fd",
    "trace-mixed": "b77708e6e915d4dcedfd3394f2932636eac541c72ba9c913c1cf35262f8d1bc2",
    "trace-mixed-small": "672503f781c31ab4383778d102cb9a9640f4bece9f08e442ed70d60597ee2008",
    "trace-lossy-reliable": "599685a08c271bd7c3fceebdf52eaded718b6fd27fd2b7e9c9238a7d8996d025",
    "trace-lossy-burst": "e15c6743557a43c2cd8c6cb2b594f3d3fa4098884c3b5b8cfa7254c2f768f38c",
    "trace-lossy-unreliable": "0710a65781e93712f04e37ab7806efb44e36e8a98605b6b6491f549832f5eedc",
    "trace-outage-uplink": "3eee6c7f3b6666ad0784150e2027d2b37b752a9dd3213c9933f78892ada76b37",
    "trace-outage-drop": "fcf5c601b67a41ab38392409d02d2e024cecfcb287e3e43070a0bd2af9ad800d",
    "trace-outage-downlink-jitter": (
        "96205a5658492e9c8be2fdc0fa7293484902e3fdd2d833eff076c4dd158f9d49"
    ),
    "trace-then-rate": "a9497e1d8cdeee76a68ad4cbe743e3c171a9290b0d4e16b58c1cf6f1e19f1ee9",
    "rate-burst": "c6ddf816aeaa3107e66cb3a5e54d141ad76403a6cfe0e344cdb96597014f74ab",
    "rate-paced": "76aec6aea55c25cb0db8b1ea819384809f877e731e7d4d0d40acac684745b61d",
    "rate-mixed": "acbadf6a9733c41bdb8700a1698ad851202e8ca6d1555150e0823b63fcba7542",
    "rate-lossy-reliable": "c7c1ec5a2b00864e39bb616b21ba2b81be5dcf879822ae24f9cf8411f57b24cf",
    "rate-outage-drop": "87046726c1e8c7c3db3961514faf638e620af368a11ed7c8702a90789b67aaae",
    "rate-switched": "0da27b4826f2c62c9cfeae06ae378f35f1c6b478a3e66367e4c94f19484c18d0",
}


@pytest.fixture(scope="module")
def trace(tmp_path_factory: pytest.TempPathFactory) -> Path:
    return synthetic_trace(tmp_path_factory.mktemp("trace") / "synthetic.mahi")


@pytest.mark.parametrize("name", sorted(GOLDEN))
def test_delivery_times_are_those_of_the_previous_implementation(name: str, trace: Path) -> None:
    assert digest(workloads(trace)[name]()) == GOLDEN[name]


def unrolled_opportunities_ms(stamps_ms: list[int], from_ms: int, count: int) -> list[int]:
    """The trace's opportunities at or after from_ms, by repeating it period after period."""
    period, out, cycle = stamps_ms[-1], [], 0
    while len(out) < count:
        out.extend(cycle * period + s for s in stamps_ms if cycle * period + s >= from_ms)
        cycle += 1
    return out[:count]


def test_backlogged_burst_across_the_loop_point_by_hand() -> None:
    # Opportunities at 2, 2, 5, 10 ms, then 12, 12, 15, 20 ms...: a burst at 7 ms of
    # full opportunities leaves one packet per opportunity from 10 ms on.
    uplink = make_link(LinkConfig(delay=CONSTANT_10MS, trace_file=str(SMALL_TRACE), header_bytes=0))
    deliveries_ms = [uplink.transmit(7_000, 1_500) // 1_000 for _ in range(9)]  # type: ignore[operator]
    assert deliveries_ms == [20, 22, 22, 25, 30, 32, 32, 35, 40]  # + 10 ms of delay


def test_long_backlogged_burst_leaves_at_the_opportunity_of_its_last_byte() -> None:
    # 1000-byte packets share opportunities: packet i's last byte is byte 1000·(i+1)
    # of the backlog, carried by opportunity ⌈1000·(i+1) / 1500⌉ counted from 7 ms.
    count = 3_000  # 2,000 opportunities, 500 loops of the trace, past the prune threshold
    uplink = make_link(LinkConfig(trace_file=str(SMALL_TRACE), header_bytes=0))
    deliveries = [uplink.transmit(7_000, 1_000) for _ in range(count)]
    opportunities = unrolled_opportunities_ms(read_mahimahi(SMALL_TRACE), 7, 2_000)
    expected = [opportunities[-(-1_000 * (i + 1) // 1_500) - 1] * 1_000 for i in range(count)]
    assert deliveries == expected


def reference_rate_booking(
    booked: list[tuple[float, float]], arrival: float, duration: float
) -> float:
    """The booking-by-booking calendar the run-based one replaced (quadratic, exact)."""
    start = arrival
    for booked_start, booked_end in booked:
        if booked_end <= start:
            continue
        if booked_start >= start + duration:
            break
        start = booked_end
    booked.append((start, start + duration))
    booked.sort()
    return start


@pytest.mark.parametrize("seed", range(6))
def test_rate_calendar_places_every_packet_as_booking_by_booking(seed: int) -> None:
    # Zero-length packets, exact back-to-back fits and future bookings (retransmissions)
    # exercise the joins of runs; the clock moves forward as in Link.transmit.
    rng = np.random.default_rng(seed)
    calendar, booked, clock = Calendar(), [], 0.0
    for _ in range(600):
        clock += float(rng.choice([0, 0, 1, 2, 5]))
        calendar.forget_before(clock)
        booked = [b for b in booked if b[1] > clock]
        arrival = clock + float(rng.choice([0, 0, 0, 3, 8, 40]))
        duration = float(rng.choice([0, 1, 2, 3, 0.5]))
        assert calendar.book(arrival, duration) == reference_rate_booking(booked, arrival, duration)
