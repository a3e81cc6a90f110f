"""Interval estimates and paired tests against scipy and textbook formulas."""

from __future__ import annotations

import math
import subprocess
import sys

import numpy as np
import pytest
from scipy import stats as sps

from spo_des.analysis import stats

IDLE_S = np.array([1.2, 3.4, 2.2, 5.1, 0.3, 2.8, 4.4, 2.0, 1.7])


def _textbook_percentile(resampled: np.ndarray) -> tuple[float, float]:
    low, high = np.percentile(resampled[np.isfinite(resampled)], [2.5, 97.5])
    return float(low), float(high)


def test_bootstrap_is_the_percentile_interval_of_resampled_means() -> None:
    # By hand: 2000 resamples of n indices drawn as scipy draws them, their means,
    # the 2.5th and 97.5th percentiles.
    ours = stats.bootstrap_ci(IDLE_S, np.random.default_rng(7))
    index = np.random.default_rng(7).integers(0, IDLE_S.size, (stats.N_RESAMPLES, IDLE_S.size))
    low, high = _textbook_percentile(IDLE_S[index].mean(axis=-1))
    assert ours.value == pytest.approx(IDLE_S.mean(), abs=1e-15)
    assert ours.low == pytest.approx(low, abs=1e-12)
    assert ours.high == pytest.approx(high, abs=1e-12)
    median = stats.bootstrap_ci(IDLE_S, np.random.default_rng(7), statistic=np.median)
    low, high = _textbook_percentile(np.median(IDLE_S[index], axis=-1))
    assert (median.value, median.low, median.high) == (np.median(IDLE_S), low, high)


def test_seeded_bootstrap_is_reproducible_and_keyed() -> None:
    a = stats.bootstrap_ci(IDLE_S, stats.stream_seed(7, "mean", 0, "spo", "idle_s"))
    b = stats.bootstrap_ci(IDLE_S, stats.stream_seed(7, "mean", 0, "spo", "idle_s"))
    c = stats.bootstrap_ci(IDLE_S, stats.stream_seed(7, "mean", 0, "nftc", "idle_s"))
    assert a == b
    assert a.low != c.low or a.high != c.high


def test_bootstrap_degenerate_samples() -> None:
    rng = np.random.default_rng(0)
    assert stats.bootstrap_ci([2.5], rng) == stats.Estimate(2.5, 2.5, 2.5)
    assert stats.bootstrap_ci([4.0, 4.0, 4.0], rng) == stats.Estimate(4.0, 4.0, 4.0)
    assert stats.bootstrap_ci([1.0, np.nan, 3.0], rng).value == 2.0  # NaN = undefined, dropped
    assert all(math.isnan(x) for x in stats.bootstrap_ci([np.nan], rng))


@pytest.mark.parametrize(("k", "n"), [(7, 20), (0, 10), (10, 10), (1, 3), (29, 30)])
def test_wilson_is_the_textbook_formula(k: int, n: int) -> None:
    ours = stats.wilson_interval(k, n)
    assert ours.value == k / n
    z, p = 1.959963984540054, k / n  # textbook: (p + z²/2n ± z√(p(1−p)/n + z²/4n²)) / (1 + z²/n)
    centre = (p + z * z / (2 * n)) / (1 + z * z / n)
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / (1 + z * z / n)
    assert ours.low == pytest.approx(max(0.0, centre - half), abs=1e-12)
    assert ours.high == pytest.approx(min(1.0, centre + half), abs=1e-12)
    assert 0.0 <= ours.low <= ours.value <= ours.high <= 1.0
    assert all(math.isnan(x) for x in stats.wilson_interval(0, 0))


def test_holm_matches_the_step_down_definition() -> None:
    p = [0.01, 0.04, 0.03, 0.005, np.nan, 0.5]
    # By hand, m = 5 valid: sorted 0.005, 0.01, 0.03, 0.04, 0.5 → ×5, ×4, ×3, ×2, ×1
    # = 0.025, 0.04, 0.09, 0.08→0.09 (monotone), 0.5.
    expected = [0.04, 0.09, 0.09, 0.025, np.nan, 0.5]
    np.testing.assert_allclose(stats.holm(p), expected, rtol=0, atol=1e-15)
    assert stats.holm([0.3, 0.6]).tolist() == [0.6, 0.6]
    assert stats.holm([]).size == 0


def test_wilcoxon_matches_scipy_and_handles_ties() -> None:
    x = np.array([2.1, 3.0, 2.6, 4.1, 1.9, 3.3, 2.8, 3.9])
    y = np.array([1.0, 2.8, 1.1, 2.0, 2.0, 1.5, 1.2, 2.2])
    assert stats.wilcoxon_p(x - y) == sps.wilcoxon(x, y).pvalue
    assert stats.wilcoxon_p(np.zeros(5)) == 1.0
    assert math.isnan(stats.wilcoxon_p([0.0, 0.0, 1.0]))


def test_paired_compare_sign_and_relative_change() -> None:
    baseline = np.array([4.0, 5.0, 6.0, 5.5, 4.5, 5.2])
    strategy = baseline * 0.4  # idles 60% less, pair by pair
    est = stats.paired_compare(strategy, baseline, np.random.default_rng(3))
    assert est.n_pairs == 6
    assert est.median_diff.value == pytest.approx(float(np.median(strategy - baseline)))
    assert est.median_diff.high < 0
    assert est.relative_change == pytest.approx((-0.6, -0.6, -0.6))
    assert est.p_value == sps.wilcoxon(strategy - baseline).pvalue
    flipped = stats.paired_compare(baseline, strategy, np.random.default_rng(3))
    assert flipped.median_diff.value == -est.median_diff.value
    assert flipped.relative_change.value == pytest.approx(1.5)


def test_paired_compare_drops_undefined_pairs() -> None:
    est = stats.paired_compare([1.0, np.nan, 3.0], [0.5, 2.0, np.nan], np.random.default_rng(0))
    assert est.n_pairs == 1
    assert est.median_diff == stats.Estimate(0.5, 0.5, 0.5)
    assert math.isnan(est.p_value)


def test_importing_the_analysis_does_not_load_matplotlib() -> None:
    code = (
        "import sys, spo_des.analysis; print(sorted({'matplotlib', 'seaborn'} & set(sys.modules)))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"


def test_paired_relative_change_leaves_out_resamples_with_a_zero_baseline() -> None:
    # A baseline that is mostly 0 (blocking's discarded predictions): some of the
    # resamples have a baseline mean of 0, where mean(x)/mean(y) − 1 is undefined.
    baseline = np.array([0.0, 0.0, 0.0, 0.0, 2.0, 0.0, 0.0, 1.0])
    strategy = np.array([3.0, 5.0, 2.0, 4.0, 6.0, 1.0, 3.0, 2.0])
    est = stats.paired_compare(strategy, baseline, np.random.default_rng(11))
    index = np.random.default_rng(11).integers(0, 8, (stats.N_RESAMPLES, 8))
    with np.errstate(divide="ignore", invalid="ignore"):
        ratio = strategy[index].mean(axis=-1) / baseline[index].mean(axis=-1) - 1.0
    assert not np.isfinite(ratio).all()  # the case this test is about does occur
    assert est.relative_change.value == pytest.approx(strategy.mean() / baseline.mean() - 1.0)
    assert (est.relative_change.low, est.relative_change.high) == pytest.approx(
        _textbook_percentile(ratio), abs=1e-12
    )
    median = _textbook_percentile(np.median(strategy[index] - baseline[index], axis=-1))
    assert (est.median_diff.low, est.median_diff.high) == pytest.approx(median, abs=1e-12)
