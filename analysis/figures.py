"""Figures drawn from the estimate tables, and the set of figures a report holds.

Each figure is written as ``figures/<name>.png``; :func:`write_figures` returns the
names with their captions, in report order.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np
import pandas as pd
from spo_des.analysis import plotting as pl
from spo_des.analysis import traces
from spo_des.analysis.load import Results
from spo_des.analysis.tables import METRIC_BY_COLUMN, METRICS


class FigureFile(NamedTuple):
    """A written figure and the sentence under it."""

    path: Path
    caption: str


def _label(column: str) -> str:
    metric = METRIC_BY_COLUMN[column]
    return f"{metric.title} ({metric.unit})" if metric.unit else metric.title


def _estimates(table: pd.DataFrame, column: str) -> pd.DataFrame:
    return table[table["metric"] == column]


def metric_figure(
    table: pd.DataFrame, column: str, strategies: Sequence[str], labels: dict[int, str]
) -> Any:
    """Mean and 95% CI of one metric per strategy; one marker series per sweep point."""
    fig, (ax,) = pl.new_figure()
    rows = _estimates(table, column)
    points = list(labels)
    width = 0.6 / max(len(points), 1)
    markers = "osD^v<>p*h"
    for i, point in enumerate(points):
        own = rows[rows["point"] == point].set_index("strategy").reindex(list(strategies))
        x = np.arange(len(strategies)) + (i - (len(points) - 1) / 2) * width
        err = _yerr(own)
        ax.errorbar(x, own["mean"], yerr=err, fmt=markers[i % len(markers)], capsize=4,
                    label=labels[point], color=f"C{i}")  # fmt: skip
    ax.set_xticks(np.arange(len(strategies)), list(strategies))
    ax.set_xlabel("strategy")
    ax.set_ylabel(_label(column))
    ax.set_title(f"{METRIC_BY_COLUMN[column].title.capitalize()} per strategy (mean, 95% CI)")
    if len(points) > 1:
        ax.legend(title="sweep point", fontsize="small")
    return fig


def _yerr(own: pd.DataFrame) -> np.ndarray:
    """Asymmetric error bars from interval bounds (zero where undefined)."""
    mean = own["mean"].to_numpy(dtype=float)
    low = np.nan_to_num(mean - own["ci_low"].to_numpy(dtype=float))
    high = np.nan_to_num(own["ci_high"].to_numpy(dtype=float) - mean)
    return np.vstack([np.maximum(low, 0), np.maximum(high, 0)])


def tradeoff_figure(
    table: pd.DataFrame, point: int, strategies: Sequence[str], colours: dict[str, Any]
) -> Any:
    """Idle time against discarded predictions, one point per strategy with CI bars."""
    fig, (ax,) = pl.new_figure(height_in=4.2)
    idle = _estimates(table, "idle_s").query("point == @point").set_index("strategy")
    waste = _estimates(table, "pred_discarded").query("point == @point").set_index("strategy")
    for strategy in strategies:
        if strategy not in idle.index or not np.isfinite(_yerr(idle.loc[[strategy]])).all():
            continue
        xe = _yerr(waste.loc[[strategy]])
        ye = _yerr(idle.loc[[strategy]])
        x, y = waste.loc[strategy, "mean"], idle.loc[strategy, "mean"]
        ax.errorbar([x], [y], xerr=xe, yerr=ye, fmt="o", capsize=4, color=colours[strategy])
        ax.annotate(strategy, (x, y), xytext=(6, 6), textcoords="offset points", fontsize="small")
    ax.set_xlabel(_label("pred_discarded"))
    ax.set_ylabel(_label("idle_s"))
    ax.set_title("Efficiency trade-off: idle time vs wasted predictions (mean, 95% CI)")
    return fig


def sweep_axis(results: Results) -> tuple[str, dict[int, float], bool]:
    """The swept parameter's name and each point's x value.

    With one numeric parameter the x axis is that parameter; otherwise points are
    placed at their index and named by their labels (the bool says which).
    """
    values = {int(p["index"]): p.get("values", {}) for p in results.manifest.get("points", [])}
    keys = {k for v in values.values() for k in v}
    if len(keys) == 1:
        (key,) = keys
        xs = {i: v.get(key) for i, v in values.items()}
        if all(isinstance(x, (int, float)) and not isinstance(x, bool) for x in xs.values()):
            return key, {i: float(x) for i, x in xs.items()}, True
    return "sweep point", {p: float(p) for p in results.points}, False


def sweep_figure(
    table: pd.DataFrame, column: str, results: Results, colours: dict[str, Any]
) -> Any:
    """One metric against the swept parameter, a line per strategy with its CI band."""
    name, xs, numeric = sweep_axis(results)
    label = _label(column) if column in METRIC_BY_COLUMN else "success rate"
    fig, (ax,) = pl.new_figure()
    rows = _estimates(table, column)
    for strategy in results.strategies:
        own = rows[rows["strategy"] == strategy].copy()
        own["x"] = own["point"].map(xs)
        own = own.dropna(subset=["x"]).sort_values("x")
        ax.plot(own["x"], own["mean"], "o-", color=colours[strategy], label=strategy)
        ax.fill_between(own["x"], own["ci_low"], own["ci_high"], color=colours[strategy],
                        alpha=0.18, lw=0)  # fmt: skip
    if not numeric:
        ax.set_xticks(list(xs.values()), [results.point_label(p) for p in xs])
    ax.set_xlabel(name)
    ax.set_ylabel(label)
    ax.set_title(f"{label.capitalize()} against {name} (mean, 95% CI)")
    ax.legend(fontsize="small")
    return fig


def success_as_metric(success: pd.DataFrame) -> pd.DataFrame:
    """The success table in the shape of the metric table, for the sweep plots."""
    return pd.DataFrame(
        {
            "point": success["point"],
            "strategy": success["strategy"],
            "metric": "success_rate",
            "mean": success["success_rate"],
            "ci_low": success["success_low"],
            "ci_high": success["success_high"],
        }
    )


def write_figures(
    results: Results,
    table: pd.DataFrame,
    success: pd.DataFrame,
    baselines: Sequence[str],
    out: Path,
) -> list[FigureFile]:
    """Render every figure of the report into ``out`` (the figures folder)."""
    strategies = results.strategies
    colours = pl.palette(strategies)
    point = results.points[0]
    where = f"sweep point {results.point_label(point)}" if len(results.points) > 1 else "the run"
    ticks = results.ticks[results.ticks["point"] == point]
    eps = results.episodes[results.episodes["point"] == point]
    epsilon = eps.groupby("strategy")["epsilon_base"].first().to_dict()
    labels = {p: results.point_label(p) for p in results.points}
    timeline = next((s for s in strategies if s not in baselines), strategies[0])
    plan: list[tuple[str, str, Any]] = [
        ("horizon_k", f"Horizon K over time ({where}).",
         lambda: traces.horizon_figure(ticks, strategies, colours)),
        ("tracking_error", f"Verifier error e_t with ε_base, misses as crosses ({where}).",
         lambda: traces.tracking_figure(ticks, strategies, colours, epsilon)),
        ("idle", "Idle time per strategy.",
         lambda: metric_figure(table, "idle_s", strategies, labels)),
        ("discarded", "Discarded predicted steps per strategy.",
         lambda: metric_figure(table, "pred_discarded", strategies, labels)),
        ("tradeoff", f"Idle time against discarded predictions ({where}).",
         lambda: tradeoff_figure(table, point, strategies, colours)),
        ("staleness_cdf", f"Staleness of executed actions ({where}).",
         lambda: traces.staleness_figure(ticks, strategies, colours)),
        ("timeline", f"One episode of {timeline} ({where}).",
         lambda: traces.timeline_figure(ticks, timeline, colours[timeline])),
    ]  # fmt: skip
    if len(results.points) > 1:
        both = pd.concat([table, success_as_metric(success)], ignore_index=True)
        for column in [*(m.column for m in METRICS), "success_rate"]:
            plan.append((f"sweep_{column}", f"{column} across the sweep.",
                         lambda c=column: sweep_figure(both, c, results, colours)))  # fmt: skip
    files = []
    with pl.style():
        for name, caption, draw in plan:
            files.append(FigureFile(pl.save(draw(), out / f"{name}.png"), caption))
    return files
