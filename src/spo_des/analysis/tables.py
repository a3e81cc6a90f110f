"""Per-strategy estimates and paired comparisons, as tidy frames.

Each table is one row per (sweep point, strategy[, baseline], metric), so it can be
written to CSV as is and pivoted for the report. Intervals are seeded from the run's
seed and the row's key (see :func:`stats.stream_seed`).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence
from typing import Any, NamedTuple

import numpy as np
import pandas as pd

from spo_des.analysis import stats


class Metric(NamedTuple):
    """An episode column, how to name it in prose, and which way is better."""

    column: str
    title: str
    unit: str
    lower_is_better: bool | None  # None: neither direction is better in itself
    noun: str = ""  # how a sentence names it, when the title does not read as one


#: The paper defines neither "discarded predictions" nor its hit rate η precisely, so both
#: readings are shown (docs/paper_comparison.md): discards on a miss (Algorithm 1's one
#: discard) and of every cause; η per check or request, and per control tick.
METRICS: list[Metric] = [
    Metric("sim_time_s", "task time", "s", True),
    Metric("idle_s", "idle time", "s", True),
    Metric("hit_rate", "hit rate per request", "", False, "cache hit rate per check or request"),
    Metric(
        "hit_rate_ticks", "hit rate per tick", "", False, "share of ticks served from the cache"
    ),
    Metric("mean_K", "mean horizon K", "steps", None),
    Metric(
        "pred_discarded", "discarded, all causes", "steps", True, "number of discarded predictions"
    ),
    Metric(
        "pred_flushed",
        "discarded on a miss",
        "steps",
        True,
        "number of predictions flushed on a miss",
    ),
    Metric("e_max", "max tracking error", "", True),
    # Predicted vs observed position of each executed cached action (src/spo_des/sim/deviation.py):
    # the tube's bound in metres, which e (a whitened number) does not give.
    Metric("dev_ee_max_m", "max end-effector deviation", "m", True),
    Metric("dev_obj_max_m", "max object deviation", "m", True),
    Metric("dev_p95_m", "p95 position deviation", "m", True),
    Metric("staleness_p99_ms", "p99 staleness", "ms", True),
    Metric("bytes_down", "downlink traffic", "bytes", True),
]
METRIC_BY_COLUMN = {m.column: m for m in METRICS}
SUMMARY_METRICS = [
    "sim_time_s", "idle_s", "hit_rate", "hit_rate_ticks", "mean_K", "pred_discarded",
    "pred_flushed",
]  # fmt: skip


def metric_table(
    episodes: pd.DataFrame, strategies: Sequence[str], points: Sequence[int], seed: int
) -> pd.DataFrame:
    """Mean and 95% percentile-bootstrap CI of every metric, per point and strategy."""
    rows = []
    for point in points:
        for strategy in strategies:
            group = _group(episodes, point, strategy)
            for metric in METRICS:
                rng = stats.stream_seed(seed, "mean", point, strategy, metric.column)
                est = stats.bootstrap_ci(group[metric.column].to_numpy(), rng)
                rows.append(
                    {
                        "point": point,
                        "strategy": strategy,
                        "metric": metric.column,
                        "n": int(np.isfinite(group[metric.column].astype(float)).sum()),
                        "mean": est.value,
                        "ci_low": est.low,
                        "ci_high": est.high,
                    }
                )
    return pd.DataFrame(
        rows, columns=["point", "strategy", "metric", "n", "mean", "ci_low", "ci_high"]
    )


def success_table(
    episodes: pd.DataFrame, strategies: Sequence[str], points: Sequence[int], seed: int
) -> pd.DataFrame:
    """Success rate with a Wilson interval, and completed sub-goals with a bootstrap CI."""
    rows = []
    for point in points:
        for strategy in strategies:
            group = _group(episodes, point, strategy)
            n = len(group)
            wins = int(group["success"].astype(bool).sum())
            rate = stats.wilson_interval(wins, n)
            rng = stats.stream_seed(seed, "subgoals", point, strategy)
            sub = stats.bootstrap_ci(group["subgoals_done"].to_numpy(), rng)
            total = group["subgoals_total"].max() if n else np.nan
            rows.append(
                {
                    "point": point,
                    "strategy": strategy,
                    "n": n,
                    "successes": wins,
                    "success_rate": rate.value,
                    "success_low": rate.low,
                    "success_high": rate.high,
                    "subgoals_mean": sub.value,
                    "subgoals_low": sub.low,
                    "subgoals_high": sub.high,
                    "subgoals_total": float(total),
                }
            )
    return pd.DataFrame(rows)


def _group(episodes: pd.DataFrame, point: int, strategy: str) -> pd.DataFrame:
    mask = (episodes["point"] == point) & (episodes["strategy"] == strategy)
    return episodes.loc[mask]


def paired_table(
    episodes: pd.DataFrame,
    strategies: Sequence[str],
    points: Sequence[int],
    baselines: Sequence[str],
    seed: int,
) -> pd.DataFrame:
    """Every strategy against every baseline, pair by pair (same point and replicate).

    Baselines are compared with each other once, the later against the earlier.

    Holm's correction runs per metric: the family is every (point, baseline,
    strategy) comparison of that metric, the set of tests that answer one question
    ("which strategies idle less?"). A family over all metrics at once would make a
    10-replicate run unable to show any effect (Wilcoxon's smallest p there is 0.002).
    """
    rows = []
    # A fleet's robots are episodes of their own: robot r pairs with robot r.
    key = ["replicate", "robot"] if "robot" in episodes else ["replicate"]
    for point in points:
        for i, base in enumerate(baselines):
            base_rows = _group(episodes, point, base)
            for strategy in strategies:
                # A baseline already compared against an earlier one is not compared back.
                if strategy in baselines[: i + 1] or base_rows.empty:
                    continue
                other = _group(episodes, point, strategy)
                joined = other.merge(base_rows, on=key, suffixes=("", "_base"))
                for metric in METRICS:
                    rows.append(_paired_row(joined, point, base, strategy, metric, seed))
    table = pd.DataFrame(rows, columns=PAIRED_COLUMNS)
    table["p_holm"] = np.nan
    for metric in METRICS:
        rows_of = (table["metric"] == metric.column).to_numpy()
        table.loc[rows_of, "p_holm"] = stats.holm(table.loc[rows_of, "p_value"].to_numpy())
    table["sentence"] = [sentence(row) for row in table.to_dict("records")]
    return table


PAIRED_COLUMNS = [
    "point",
    "baseline",
    "strategy",
    "metric",
    "n_pairs",
    "median_diff",
    "diff_low",
    "diff_high",
    "rel_change",
    "rel_low",
    "rel_high",
    "p_value",
]


def _paired_row(
    joined: pd.DataFrame, point: int, base: str, strategy: str, metric: Metric, seed: int
) -> dict[str, object]:
    rng = stats.stream_seed(seed, "paired", point, base, strategy, metric.column)
    x = joined[metric.column].to_numpy(dtype=float)
    y = joined[metric.column + "_base"].to_numpy(dtype=float)
    est = stats.paired_compare(x, y, rng)
    return {
        "point": point,
        "baseline": base,
        "strategy": strategy,
        "metric": metric.column,
        "n_pairs": est.n_pairs,
        "median_diff": est.median_diff.value,
        "diff_low": est.median_diff.low,
        "diff_high": est.median_diff.high,
        "rel_change": est.relative_change.value,
        "rel_low": est.relative_change.low,
        "rel_high": est.relative_change.high,
        "p_value": est.p_value,
    }


def percent(value: float, signed: bool = True) -> str:
    """A relative change as a percentage with a true minus sign ('−63%')."""
    if not np.isfinite(value):
        return "—"
    text = f"{100 * value:+.0f}%" if signed else f"{100 * abs(value):.0f}%"
    return text.replace("-", "−")


def sentence(row: Mapping[Hashable, Any]) -> str:
    """The comparison said plainly: direction, size, and whether it could be chance."""
    metric = METRIC_BY_COLUMN[str(row["metric"])]
    strategy, base = row["strategy"], row["baseline"]
    rel, p = float(row["rel_change"]), float(row["p_holm"])
    diff = float(row["median_diff"])
    if row["n_pairs"] == 0:
        return f"No paired episodes of {strategy} and {base}."
    if diff == 0 and (not np.isfinite(rel) or rel == 0):
        return f"{strategy} and {base} did not differ in {metric.noun or metric.title}."
    direction = "higher" if (rel > 0 if np.isfinite(rel) else diff > 0) else "lower"
    size = f"{percent(rel, signed=False)} " if np.isfinite(rel) else ""
    tone = ""
    if metric.lower_is_better is not None:
        better = (direction == "lower") == metric.lower_is_better
        tone = " (better)" if better else " (worse)"
    if not np.isfinite(p):
        verdict = "too few differing pairs to test"
    elif p < 0.05:
        verdict = f"too consistent to be chance (adjusted p = {p:.2g})"
    else:
        verdict = f"with this many replicates it could be chance (adjusted p = {p:.2g})"
    name = metric.noun or metric.title
    return f"{strategy}'s {name} was {size}{direction} than {base}'s{tone}; {verdict}."
