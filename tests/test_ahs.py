"""Adaptive Horizon Scaling under a scripted series of hits and misses."""

import pytest

from spo_des.strategies.ahs import AdaptiveHorizon


def test_k_sequence_under_scripted_hits_and_misses():
    ahs = AdaptiveHorizon(k_min=2, k_max=10, beta=1, epsilon_base=20.0)
    # None = the previous chunk ran out without a miss; a number = the miss error.
    script = [None, None, None, None, 50.0, None, None, 25.0, 100.0, None]
    ks = [ahs.next(error) for error in script]
    # first request: K_min; then +1, +1, +1; miss ρ=2.5 → ⌊5/2.5⌋=2; +1, +1;
    # miss ρ=1.25 → ⌊4/1.25⌋=3; miss ρ=5 → max(2, ⌊3/5⌋)=2; +1.
    assert ks == [2, 3, 4, 5, 2, 3, 4, 3, 2, 3]


def test_k_saturates_at_k_max_and_beta_steps():
    ahs = AdaptiveHorizon(k_min=2, k_max=10, beta=3, epsilon_base=20.0)
    ks = [ahs.next(None) for _ in range(6)]
    assert ks == [2, 5, 8, 10, 10, 10]


def test_small_miss_just_over_epsilon_keeps_most_of_k():
    ahs = AdaptiveHorizon(k_min=1, k_max=10, beta=1, epsilon_base=20.0)
    for _ in range(10):
        ahs.next(None)
    assert ahs.k == 10
    assert ahs.next(21.0) == 9  # ⌊10 / 1.05⌋


def test_bad_bounds_are_rejected():
    with pytest.raises(ValueError):
        AdaptiveHorizon(k_min=5, k_max=2, beta=1, epsilon_base=20.0)
