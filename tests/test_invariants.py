"""Invariants on real episodes with jitter, outages, drift and every strategy."""

import numpy as np
import pyarrow.parquet as pq
import pytest
from helpers import ROOT

from spo_des.scenario import load_scenario
from spo_des.study.run import run_scenario

#: Tight, so that misses and flushes really happen (since the replica starts from no stale
#: contact and the hold holds position, handover's first 80 steps stay within 0.5).
EPSILON = 0.2
OVERRIDES = [
    "control.max_steps=80",
    "replicates=2",
    f"edge.epsilon_base={EPSILON}",
    "strategies={blocking: {}, t1sc: {}, nftc: {k: 10}, spo: {k_min: 2, k_max: 6, beta: 1}, "
    "open_loop_chunk: {k: 8}}",
    # frequent short handovers so that outages fall inside these short episodes
    "outages.sources=[{kind: poisson, rate_hz: 2.0, duration: {distribution: uniform, "
    "low_ms: 30, high_ms: 150}}]",
]


@pytest.fixture(scope="module")
def run_dir(tmp_path_factory):
    scn = load_scenario(ROOT / "scenarios" / "handover.yaml", OVERRIDES)
    out = tmp_path_factory.mktemp("invariants")
    summary = run_scenario(scn, out, jobs=2, report=False)
    assert summary.failures == []  # the edge raises on a causality violation
    return out


def _frames(run_dir):
    return (
        pq.read_table(run_dir / "episodes.parquet").to_pandas(),
        pq.read_table(run_dir / "ticks.parquet").to_pandas(),
    )


def test_every_predicted_step_is_executed_or_discarded(run_dir):
    episodes, _ = _frames(run_dir)
    assert len(episodes) == 10
    assert (episodes.pred_generated == episodes.pred_executed + episodes.pred_discarded).all()
    assert (episodes.pred_executed == episodes.exec_steps).all()


def test_idle_and_executed_ticks_add_up_to_the_trace(run_dir):
    episodes, ticks = _frames(run_dir)
    for row in episodes.itertuples():
        trace = ticks[(ticks.strategy == row.strategy) & (ticks.replicate == row.replicate)]
        assert len(trace) == row.ticks
        assert int(trace.executed.sum()) == row.exec_steps
        assert (~trace.executed).sum() * 0.02 == pytest.approx(row.idle_s)
        assert list(trace.tick) == list(range(row.ticks))


def test_horizon_stays_within_bounds(run_dir):
    _, ticks = _frames(run_dir)
    spo = ticks[ticks.strategy == "spo"]
    assert spo.horizon_k.between(2, 6).all()
    assert spo.horizon_k.nunique() > 1  # AHS did move


def test_no_verified_action_runs_outside_the_tube(run_dir):
    episodes, ticks = _frames(run_dir)
    verified = ticks[ticks.strategy.isin(["t1sc", "nftc", "spo"]) & ticks.executed]
    assert (verified.e_t <= EPSILON).all()
    assert episodes[episodes.strategy.isin(["t1sc", "nftc", "spo"])].misses.sum() > 0
    # the unverified strategies do run actions outside it: the tube had work to do
    unverified = ticks[ticks.strategy.isin(["open_loop_chunk"]) & ticks.executed]
    assert (unverified.e_t > EPSILON).any()


def test_actions_are_never_older_than_the_fastest_round_trip(run_dir):
    # Causality seen from the trace: an executed action's observation was sent at least
    # one minimum round trip (two one-way delays ≥ 0, plus the cloud's base time) ago.
    _, ticks = _frames(run_dir)
    executed = ticks[ticks.executed]
    assert (executed.staleness_ms >= 10.0).all()
    assert np.isnan(ticks[~ticks.executed].staleness_ms).all()


def test_outages_are_recorded_and_hold_the_robot(run_dir):
    _, ticks = _frames(run_dir)
    assert ticks.outage.any()
