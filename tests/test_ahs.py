"""Adaptive Horizon Scaling under a scripted series of hits and misses."""

import pytest
from strategy_harness import ScriptedEdge, chunk

from spo_des.strategies.ahs import AdaptiveHorizon


def test_k_sequence_under_scripted_hits_and_misses():
    ahs = AdaptiveHorizon(k_min=2, k_max=10, beta=1, epsilon_base=20.0, first_horizon="k_min")
    # None = the previous chunk ran out without a miss; a number = the miss error.
    script = [None, None, None, None, 50.0, None, None, 25.0, 100.0, None]
    ks = [ahs.next(error) for error in script]
    # first request: K_min; then +1, +1, +1; miss ρ=2.5 → ⌊5/2.5⌋=2; +1, +1;
    # miss ρ=1.25 → ⌊4/1.25⌋=3; miss ρ=5 → max(2, ⌊3/5⌋)=2; +1.
    assert ks == [2, 3, 4, 5, 2, 3, 4, 3, 2, 3]


def test_k_saturates_at_k_max_and_beta_steps():
    ahs = AdaptiveHorizon(k_min=2, k_max=10, beta=3, epsilon_base=20.0, first_horizon="k_min")
    ks = [ahs.next(None) for _ in range(6)]
    assert ks == [2, 5, 8, 10, 10, 10]


def test_algorithm_1_as_printed_grows_k_before_the_first_rollout():
    """K ← K_min, then the empty-cache step adds β before the first chunk: K_min + β, and
    K_max after (K_max − K_min)/β chunks, as the paper says."""
    ahs = AdaptiveHorizon(k_min=2, k_max=10, beta=1, epsilon_base=20.0)
    ks = [ahs.next(None) for _ in range(9)]
    assert ks == [3, 4, 5, 6, 7, 8, 9, 10, 10]
    assert ks.index(10) + 1 == (10 - 2) // 1


@pytest.mark.parametrize(("first_horizon", "first_k"), [("k_min_plus_beta", 3), ("k_min", 2)])
def test_spo_first_request_asks_for_the_first_horizon(first_horizon, first_k):
    params = {"k_min": 2, "k_max": 10, "beta": 1, "first_horizon": first_horizon}
    edge = ScriptedEdge("spo", params)
    edge.step()
    edge.deliver(chunk(0, [1.0] * first_k))
    edge.run(first_k + 1)  # the chunk runs out; the next request grows K by β
    assert [d.request.horizon for _, d in edge.sent] == [first_k, first_k + 1]


def test_spo_flushes_on_a_miss_holds_and_asks_for_a_horizon_cut_by_rho():
    """Algorithm 1's edge: a hit runs the cached action; a miss flushes the cache, holds
    (SafeStop) and requests at once, K cut to ⌊K/ρ⌋ with ρ = e_miss/ε."""
    edge = ScriptedEdge("spo", {"k_min": 1, "k_max": 10, "beta": 1}, epsilon=1.0)
    edge.step()  # empty cache: the first request, K_min + β = 2
    edge.deliver(chunk(0, [1.0, 2.0]))
    assert edge.run(2) == [1.0, 2.0]
    edge.step()  # ran out without a miss: K = 3
    edge.deliver(chunk(1, [3.0, 4.0, 5.0]))
    assert edge.run(1) == [3.0]
    decision = edge.step([1.5, 0.0])  # e = 1.5 > ε: a miss
    assert decision.entry is None and decision.miss
    assert edge.counters.flushed == 2  # the missed entry and the one behind it
    assert [d.request.horizon for _, d in edge.sent] == [2, 3, 2]  # ⌊3 / 1.5⌋


def test_small_miss_just_over_epsilon_keeps_most_of_k():
    ahs = AdaptiveHorizon(k_min=1, k_max=10, beta=1, epsilon_base=20.0)
    for _ in range(10):
        ahs.next(None)
    assert ahs.k == 10
    assert ahs.next(21.0) == 9  # ⌊10 / 1.05⌋


def test_bad_bounds_are_rejected():
    with pytest.raises(ValueError):
        AdaptiveHorizon(k_min=5, k_max=2, beta=1, epsilon_base=20.0)
