"""Interval estimates and paired tests for per-episode metrics.

Everything here is a pure function of its inputs and of a seed, so a report is
reproducible to the byte. The bootstrap is the *percentile* bootstrap: with the few
replicates a scenario typically has (5–30), BCa's acceleration estimate is itself
noisy, and the percentile interval is the one readers can check by hand.
"""

from __future__ import annotations

import zlib
from collections.abc import Callable, Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
from scipy import stats as sps

FloatArray = npt.NDArray[np.float64]

#: Bootstrap resamples per interval; enough for a stable 95% percentile interval.
N_RESAMPLES = 2000
LEVEL = 0.95


class Estimate(NamedTuple):
    """A point estimate with the bounds of its confidence interval."""

    value: float
    low: float
    high: float


def stream_seed(seed: int, *key: object) -> np.random.Generator:
    """A generator for one interval, keyed by what it estimates.

    Keying by name rather than drawing from one shared generator means adding a
    strategy or a metric to a report does not move any other interval.
    """
    digest = zlib.crc32("|".join(str(part) for part in key).encode())
    return np.random.default_rng([seed, digest])


def _clean(values: npt.ArrayLike) -> FloatArray:
    """Finite values only: NaN marks 'not defined for this episode' in the schema."""
    arr = np.asarray(values, dtype=np.float64).ravel()
    return arr[np.isfinite(arr)]


def bootstrap_ci(
    values: npt.ArrayLike,
    rng: np.random.Generator,
    statistic: Callable[[FloatArray], FloatArray] | None = None,
    n_resamples: int = N_RESAMPLES,
    level: float = LEVEL,
) -> Estimate:
    """Percentile-bootstrap interval of ``statistic`` (default: the mean).

    ``statistic`` takes a (resamples, n) array and reduces the last axis. Resamples
    are drawn as ``rng.integers(0, n, (n_resamples, n))``, the same draw as
    ``scipy.stats.bootstrap``, so the two agree for the same generator state.
    """
    stat = statistic or (lambda a: np.mean(a, axis=-1))
    arr = _clean(values)
    if arr.size == 0:
        return Estimate(float("nan"), float("nan"), float("nan"))
    point = float(stat(arr[np.newaxis, :])[0])
    if arr.size == 1:
        return Estimate(point, point, point)
    index = rng.integers(0, arr.size, (n_resamples, arr.size))
    return _percentile_estimate(point, stat(arr[index]), level)


def wilson_interval(successes: int, n: int, level: float = LEVEL) -> Estimate:
    """Wilson score interval of a success rate; sound even at 0/n and n/n."""
    if n == 0:
        return Estimate(float("nan"), float("nan"), float("nan"))
    z = float(sps.norm.ppf(0.5 + level / 2.0))
    p = successes / n
    denom = 1.0 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * np.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return Estimate(p, float(max(0.0, centre - half)), float(min(1.0, centre + half)))


def wilcoxon_p(differences: npt.ArrayLike) -> float:
    """Two-sided Wilcoxon signed-rank p-value of paired differences.

    All-zero differences mean the strategies behaved identically on every pair:
    p = 1, not an error. Fewer than two non-zero pairs give no test (NaN).
    """
    diff = _clean(differences)
    if diff.size == 0:
        return float("nan")
    if not np.any(diff != 0):
        return 1.0
    if np.count_nonzero(diff) < 2:
        return float("nan")
    return float(sps.wilcoxon(diff, zero_method="wilcox").pvalue)


def holm(pvalues: Sequence[float] | npt.ArrayLike) -> FloatArray:
    """Holm step-down adjusted p-values; NaN entries stay NaN and are not counted."""
    p = np.asarray(pvalues, dtype=np.float64)
    adjusted = np.full(p.shape, np.nan)
    valid = np.flatnonzero(np.isfinite(p))
    m = valid.size
    if m == 0:
        return adjusted
    order = valid[np.argsort(p[valid], kind="stable")]
    scaled = (m - np.arange(m)) * p[order]
    adjusted[order] = np.minimum(1.0, np.maximum.accumulate(scaled))
    return adjusted


class PairedEstimate(NamedTuple):
    """Paired comparison of a strategy against a baseline (strategy − baseline)."""

    n_pairs: int
    median_diff: Estimate
    relative_change: Estimate  # mean(strategy)/mean(baseline) − 1
    p_value: float


def paired_compare(
    strategy: npt.ArrayLike, baseline: npt.ArrayLike, rng: np.random.Generator
) -> PairedEstimate:
    """Compare two aligned samples pair by pair.

    Pairs are resampled together, so the interval keeps the common-random-number
    correlation that makes paired comparisons tight. Pairs where either value is
    undefined (NaN) are left out.
    """
    x = np.asarray(strategy, dtype=np.float64)
    y = np.asarray(baseline, dtype=np.float64)
    keep = np.isfinite(x) & np.isfinite(y)
    x, y = x[keep], y[keep]
    n = int(x.size)
    nan = Estimate(float("nan"), float("nan"), float("nan"))
    if n == 0:
        return PairedEstimate(0, nan, nan, float("nan"))
    index = rng.integers(0, n, (N_RESAMPLES, n)) if n > 1 else np.zeros((1, 1), dtype=int)
    diff = x - y
    median = _percentile_estimate(float(np.median(diff)), np.median(diff[index], axis=-1))
    relative = nan
    if np.mean(y) != 0:
        boot_y = np.mean(y[index], axis=-1)
        with np.errstate(divide="ignore", invalid="ignore"):
            boot_rel = np.mean(x[index], axis=-1) / boot_y - 1.0
        relative = _percentile_estimate(float(np.mean(x) / np.mean(y) - 1.0), boot_rel)
    return PairedEstimate(n, median, relative, wilcoxon_p(diff))


def _percentile_estimate(point: float, resampled: FloatArray, level: float = LEVEL) -> Estimate:
    """Percentile interval from bootstrap replicates (non-finite ones dropped)."""
    finite = resampled[np.isfinite(resampled)]
    if finite.size == 0:
        return Estimate(point, float("nan"), float("nan"))
    alpha = (1.0 - level) / 2.0
    low, high = np.percentile(finite, [100 * alpha, 100 * (1 - alpha)])
    return Estimate(point, float(low), float(high))
