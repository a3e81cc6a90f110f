"""Delay distributions against scipy's, and correlation that keeps the marginal."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate, stats

from spo_des.network.config import DelayConfig
from spo_des.network.delay import PARETONORMAL_STD, DelaySampler

DATA = Path(__file__).parent / "data"
N = 20_000
# KS tests reject at 0.1%: under the right distribution p is uniform, so a fixed seed
# fails one time in a thousand; a wrong scale or shape gives p ≈ 0 at these sizes.
ALPHA = 0.001
MEAN_MS, JITTER_MS = 50.0, 10.0


def draws(cfg: DelayConfig, n: int = N, seed: int = 7) -> np.ndarray:
    sampler = DelaySampler(cfg, np.random.default_rng(seed))
    return np.array([sampler.draw(0) for _ in range(n)])


def config(distribution: str, correlation: float = 0.0) -> DelayConfig:
    return DelayConfig(distribution, MEAN_MS, JITTER_MS, correlation, None)


def reference(distribution: str) -> stats.rv_continuous:
    """The scipy distribution a draw (in µs) should follow."""
    mean, jitter = MEAN_MS * 1e3, JITTER_MS * 1e3
    if distribution == "uniform":
        return stats.uniform(loc=mean - jitter, scale=2 * jitter)
    if distribution == "normal":
        return stats.norm(mean, jitter)
    if distribution == "lognormal":
        sigma2 = math.log1p((jitter / mean) ** 2)
        return stats.lognorm(s=math.sqrt(sigma2), scale=math.exp(math.log(mean) - sigma2 / 2))
    scale = jitter / math.sqrt(0.75)  # Pareto(α=3, x_m=1) has std √0.75 and mean 1.5
    return stats.pareto(b=3, loc=mean - 1.5 * scale, scale=scale)


def paretonormal_reference(n: int, seed: int) -> np.ndarray:
    """netem's construction from scipy's quantiles: .25·normal + .75·pareto at one u."""
    u = np.random.default_rng(seed).random(n)
    pareto = (stats.pareto.ppf(u, 3) - 1.5) / math.sqrt(0.75)
    unit = (0.25 * stats.norm.ppf(u) + 0.75 * pareto) / PARETONORMAL_STD
    return MEAN_MS * 1e3 + JITTER_MS * 1e3 * unit


@pytest.mark.parametrize("distribution", ["uniform", "normal", "lognormal", "pareto"])
def test_distribution_matches_scipy(distribution: str) -> None:
    sample = draws(config(distribution))
    assert stats.kstest(sample, reference(distribution).cdf).pvalue > ALPHA
    expected_std = JITTER_MS * 1e3 / (math.sqrt(3) if distribution == "uniform" else 1)
    assert sample.mean() == pytest.approx(MEAN_MS * 1e3, rel=0.01)
    # Pareto(α=3) has no fourth moment, so its sample std converges slowly.
    assert sample.std() == pytest.approx(
        expected_std, rel=0.1 if distribution == "pareto" else 0.03
    )


def test_paretonormal_matches_netems_construction() -> None:
    sample = draws(config("paretonormal"))
    assert stats.ks_2samp(sample, paretonormal_reference(N, seed=99)).pvalue > ALPHA
    assert sample.mean() == pytest.approx(MEAN_MS * 1e3, rel=0.01)
    assert sample.std() == pytest.approx(JITTER_MS * 1e3, rel=0.1)  # heavy tail: see above


def test_paretonormal_std_constant() -> None:
    def integrand(u: float) -> float:
        pareto = ((1 - u) ** (-1 / 3) - 1.5) / math.sqrt(0.75)
        return float((0.25 * stats.norm.ppf(u) + 0.75 * pareto) ** 2)

    variance, _ = integrate.quad(integrand, 0, 1, limit=500)
    assert math.sqrt(variance) == pytest.approx(PARETONORMAL_STD, abs=1e-8)


def test_constant_is_exact() -> None:
    cfg = DelayConfig("constant", 12.5, 0.0, 0.0, None)
    assert set(draws(cfg, n=100)) == {12_500.0}


def test_negative_draws_clamp_at_zero() -> None:
    sample = draws(DelayConfig("normal", 1.0, 5.0, 0.0, None))
    assert sample.min() == 0.0
    assert np.mean(sample == 0.0) == pytest.approx(stats.norm.cdf(-0.2), abs=0.01)


def test_empirical_draws_the_samples_with_replacement() -> None:
    path = DATA / "network_delay_samples_ms.txt"
    sample = draws(DelayConfig("empirical", 0.0, 0.0, 0.0, str(path)), n=12_000)
    values, counts = np.unique(sample, return_counts=True)
    assert values.tolist() == [12_500.0, 12_900.0, 13_200.0, 14_000.0, 15_500.0, 30_000.0]
    assert stats.chisquare(counts).pvalue > ALPHA


def test_set_delay_shifts_and_rescales_empirical() -> None:
    path = DATA / "network_delay_samples_ms.txt"
    sampler = DelaySampler(DelayConfig("empirical", 0, 0, 0, str(path)), np.random.default_rng(1))
    samples = np.array([12.5, 14.0, 13.2, 30.0, 12.9, 15.5]) * 1e3
    sampler.set(1_000, 100.0, float(samples.std()) / 1e3 * 2)
    expected = set(np.round(100_000 + 2 * (samples - samples.mean()), 6))
    assert {round(sampler.draw(1_000), 6) for _ in range(200)} == expected


def test_set_delay_applies_from_its_time() -> None:
    sampler = DelaySampler(DelayConfig("constant", 10.0), np.random.default_rng(1))
    sampler.set(5_000, 30.0)
    assert [sampler.draw(t) for t in (0, 4_999, 5_000, 9_000)] == [10e3, 10e3, 30e3, 30e3]


def lag1(x: np.ndarray) -> float:
    return float(np.corrcoef(x[:-1], x[1:])[0, 1])


def test_correlation_gives_the_lag1_autocorrelation_of_a_normal_delay() -> None:
    sample = draws(config("normal", correlation=0.6), n=50_000)
    assert lag1(sample) == pytest.approx(0.6, abs=0.02)


@pytest.mark.parametrize("distribution", ["uniform", "normal", "pareto", "lognormal"])
def test_correlation_keeps_the_marginal(distribution: str) -> None:
    sample = draws(config(distribution, correlation=0.6), n=60_000)
    thinned = sample[::20]  # ρ^20 ≈ 4e-5: nearly independent, so the KS test is valid
    assert stats.kstest(thinned, reference(distribution).cdf).pvalue > ALPHA
    # A Gaussian copula's Spearman correlation is (6/π)·asin(ρ/2) whatever the marginal.
    spearman = stats.spearmanr(sample[:-1], sample[1:]).statistic
    assert spearman == pytest.approx(6 / math.pi * math.asin(0.3), abs=0.02)


def test_netems_own_mixing_would_shrink_the_spread() -> None:
    """The reason for the copula: (1-ρ)·u + ρ·last has std √((1-ρ)/(1+ρ)) of uniform's."""
    rng = np.random.default_rng(3)
    last, mixed = rng.random(), []
    for _ in range(N):
        last = 0.4 * rng.random() + 0.6 * last
        mixed.append(last)
    ours = draws(config("uniform", correlation=0.6))
    assert np.std(mixed) == pytest.approx(0.5 / math.sqrt(12), rel=0.03)
    assert ours.std() == pytest.approx(JITTER_MS * 1e3 / math.sqrt(3), rel=0.03)


def test_same_seed_same_draws() -> None:
    cfg = config("paretonormal", correlation=0.3)
    assert draws(cfg, n=500, seed=5).tolist() == draws(cfg, n=500, seed=5).tolist()
    assert draws(cfg, n=500, seed=5).tolist() != draws(cfg, n=500, seed=6).tolist()
