"""Outage schedules: each source's statistics, merging, determinism."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
import pytest
from scipy import stats

from spo_des.network import DurationConfig, OutageSchedule, OutagesConfig, OutageSourceConfig
from spo_des.network.outages import merge_intervals, source_intervals

DATA = Path(__file__).parent / "data"


def schedule(
    *sources: OutageSourceConfig,
    seed: int = 0,
    horizon_s: float = 10.0,
    extra: Sequence[tuple[int, int]] = (),
) -> OutageSchedule:
    cfg = OutagesConfig("buffer", sources)
    return OutageSchedule.generate(cfg, np.random.default_rng(seed), int(horizon_s * 1e6), extra)


def test_periodic_is_exact() -> None:
    source = OutageSourceConfig("periodic", period_s=1.0, duration_ms=100, offset_s=0.5)
    assert schedule(source, horizon_s=3.0).intervals == (
        (500_000, 600_000), (1_500_000, 1_600_000), (2_500_000, 2_600_000),
    )  # fmt: skip


def test_list_trace_and_extra_are_merged() -> None:
    listed = OutageSourceConfig("list", intervals=((1.0, 500.0), (1.2, 100.0), (1.5, 10.0)))
    traced = OutageSourceConfig("trace", trace_file=str(DATA / "network_outages.txt"))
    result = schedule(listed, traced, extra=[(2_600_000, 100_000), (5_000_000, 1_000)])
    # [1, 1.5) ∪ [1.2, 1.3) ∪ [1.5, 1.51) touch and overlap; the trace's [1, 1.08) lies
    # inside; its [2.5, 2.62) overlaps the extra [2.6, 2.7).
    assert result.intervals == (
        (1_000_000, 1_510_000), (2_500_000, 2_700_000), (5_000_000, 5_001_000),
    )  # fmt: skip


def test_active_release_and_total() -> None:
    outages = OutageSchedule([(100, 200), (300, 350)])
    assert [outages.active(t) for t in (99, 100, 199, 200, 325, 350)] == [
        False, True, True, False, True, False,
    ]  # fmt: skip
    assert [outages.release_us(t) for t in (50, 150, 320)] == [50, 200, 350]
    assert [outages.total_us(u) for u in (0, 150, 250, 320, 1_000)] == [0, 50, 100, 120, 150]


def test_add_merges_a_scripted_outage() -> None:
    outages = OutageSchedule([(100, 200)])
    outages.add(150, 100)
    assert outages.intervals == ((100, 250),)
    assert outages.active(240)


def test_merge_drops_empty_intervals() -> None:
    assert merge_intervals([(5, 5), (7, 9), (1, 3), (2, 4)]) == ((1, 4), (7, 9))


def test_poisson_rate_and_uniform_durations() -> None:
    duration = DurationConfig("uniform", low_ms=30, high_ms=150)
    source = OutageSourceConfig("poisson", rate_hz=2.0, duration=duration)
    raw = source_intervals(source, np.random.default_rng(4), 2_000_000_000)
    assert abs(len(raw) - 4_000) < 3 * np.sqrt(4_000)
    starts = np.array([start for start, _ in raw]) / 1e6
    assert stats.kstest(np.diff(starts), stats.expon(scale=0.5).cdf).pvalue > 0.001
    durations_ms = np.array([end - start for start, end in raw]) / 1e3
    assert stats.kstest(durations_ms, stats.uniform(30, 120).cdf).pvalue > 0.001


def test_poisson_lognormal_durations() -> None:
    duration = DurationConfig("lognormal", median_ms=80, sigma=0.5)
    source = OutageSourceConfig("poisson", rate_hz=1.0, duration=duration)
    raw = source_intervals(source, np.random.default_rng(8), 3_000_000_000)
    durations_ms = np.array([end - start for start, end in raw]) / 1e3
    assert stats.kstest(durations_ms, stats.lognorm(s=0.5, scale=80).cdf).pvalue > 0.001


def test_constant_durations_are_exact() -> None:
    source = OutageSourceConfig("poisson", rate_hz=1.0, duration=DurationConfig(value_ms=60))
    raw = source_intervals(source, np.random.default_rng(1), 100_000_000)
    assert {end - start for start, end in raw} == {60_000}


def test_markov_bad_fraction() -> None:
    source = OutageSourceConfig("markov", mean_good_s=2.0, mean_bad_ms=200.0)
    horizon_us = 5_000_000_000
    outages = schedule(source, horizon_s=horizon_us / 1e6, seed=2)
    assert outages.total_us(horizon_us) / horizon_us == pytest.approx(0.2 / 2.2, abs=0.005)
    assert not outages.active(0)  # starts in the good state


def test_same_seed_same_schedule_and_sources_do_not_disturb_each_other() -> None:
    poisson = OutageSourceConfig("poisson", rate_hz=1.0, duration=DurationConfig(value_ms=50))
    markov = OutageSourceConfig("markov", mean_good_s=1.0, mean_bad_ms=100.0)
    first = schedule(poisson, seed=3).intervals
    assert first == schedule(poisson, seed=3).intervals
    assert first != schedule(poisson, seed=4).intervals
    # A source's draws come from its own child stream: appending another leaves them be.
    both = set(schedule(poisson, markov, seed=3).intervals)
    poisson_alone = OutageSchedule.generate(
        OutagesConfig("buffer", (poisson,)), np.random.default_rng(3), 10_000_000
    )
    assert all(any(s <= a and b <= e for s, e in both) for a, b in poisson_alone.intervals)


def test_no_sources_no_outages() -> None:
    assert schedule().intervals == ()
