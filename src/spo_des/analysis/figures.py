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

from spo_des.analysis import accuracy, traces
from spo_des.analysis import plotting as pl
from spo_des.analysis.load import Results
from spo_des.analysis.sweep_pairs import first_point_differences, pairing
from spo_des.analysis.tables import METRIC_BY_COLUMN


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
    table: pd.DataFrame,
    column: str,
    strategies: Sequence[str],
    labels: dict[int, str],
    colours: dict[str, Any],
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
        if len(points) == 1:  # one point: colour by strategy, as in every other figure
            for j, strategy in enumerate(strategies):
                ax.errorbar(x[j : j + 1], own["mean"].iloc[j : j + 1], yerr=err[:, j : j + 1],
                            fmt="o", capsize=4, color=colours[strategy])  # fmt: skip
            continue
        ax.errorbar(x, own["mean"], yerr=err, fmt=markers[i % len(markers)], capsize=4,
                    label=labels[point], color=f"C{i}")  # fmt: skip
    ax.set_xticks(np.arange(len(strategies)), list(strategies))
    ax.set_xlabel("strategy")
    ax.set_ylabel(_label(column))
    if (rows["ci_low"].fillna(rows["mean"]) >= 0).all():  # a quantity: its axis starts at 0
        ax.set_ylim(bottom=0.0)
    ax.set_title(f"{METRIC_BY_COLUMN[column].title.capitalize()} per strategy (mean, 95% CI)")
    if len(points) > 1:  # many points: beside the axes, in columns of at most 12
        place = {"loc": "center left", "bbox_to_anchor": (1.0, 0.5)} if len(points) > 6 else {}
        ax.legend(title="sweep point", fontsize="small", ncols=-(-len(points) // 12), **place)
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
    ax.set_xlim(left=0.0)  # both are quantities (seconds idle, steps discarded)
    ax.set_ylim(bottom=0.0)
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


#: Sweep point labels up to this long name the sweep figure's ticks; longer ones are
#: numbered, and the caption says which number is which (``sweep_key``).
TICK_LABEL_CHARS = 24

#: The sweep figure's nine panels (the deviations in metres are in the tables).
SWEPT = [
    "sim_time_s", "idle_s", "hit_rate", "mean_K", "pred_discarded", "e_max",
    "staleness_p99_ms", "bytes_down", "success_rate",
]  # fmt: skip


def sweep_figure(
    table: pd.DataFrame, results: Results, colours: dict[str, Any], paired: bool = False
) -> Any:
    """Every metric against the swept parameter: a panel each, a line per strategy with
    its CI band, all panels sharing the x axis and one legend. ``paired``: the table
    holds differences against the first point (``sweep_pairs``), drawn about a zero line."""
    from matplotlib.figure import Figure

    name, xs, numeric = sweep_axis(results)
    fig = Figure(figsize=(pl.WIDTH_IN * 1.5, 8.4), layout="constrained")
    axes = fig.subplots(3, 3, sharex=True).ravel()
    for ax, column in zip(axes, SWEPT, strict=True):
        rows = _estimates(table, column)
        for strategy in results.strategies:
            own = rows[rows["strategy"] == strategy].copy()
            own["x"] = own["point"].map(xs)
            own = own.dropna(subset=["x"]).sort_values("x")
            colour = colours[strategy]
            ax.plot(own["x"], own["mean"], "o-", ms=4, color=colour, label=strategy)
            ax.fill_between(own["x"], own["ci_low"], own["ci_high"], color=colour, alpha=0.18, lw=0)
        label = _label(column) if column in METRIC_BY_COLUMN else "success rate"
        ax.set_ylabel(f"Δ {label}" if paired else label)
        if paired:
            ax.axhline(0.0, color="0.5", lw=0.8, zorder=0)
    if not numeric:
        names = point_names(results)
        numbered = bool(sweep_key(results))
        turn = {"fontsize": "x-small" if len(xs) > 12 else "small"} if numbered else {
            "rotation": 30, "ha": "right"}  # fmt: skip
        axes[-1].set_xticks(list(xs.values()), [names[p] for p in xs], **turn)
    for ax in axes[-3:]:
        ax.set_xlabel(name)
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside upper right", ncols=len(labels), fontsize="small")
    title = (
        "Change from the first sweep point (mean, 95% CI)"
        if paired
        else f"Metrics against {name} (mean, 95% CI)"
    )
    fig.suptitle(title, fontweight="bold")
    return fig


def point_names(results: Results) -> dict[int, str]:
    """Each sweep point's name in a figure's ticks or legend: its label, or its number
    when some label is longer than ``TICK_LABEL_CHARS`` (``sweep_key`` says which is which)."""
    labels = {p: results.point_label(p) for p in results.points}
    if max(map(len, labels.values()), default=0) <= TICK_LABEL_CHARS:
        return labels
    return {p: str(p) for p in labels}


def sweep_key(results: Results) -> str:
    """For a caption: what the numbered sweep points stand for; empty when they are named."""
    names = point_names(results)
    if all(name == results.point_label(p) for p, name in names.items()):
        return ""
    return " Sweep points: " + "; ".join(f"{p}: {results.point_label(p)}" for p in names) + "."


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


def timeline_strategy(results: Results, baselines: Sequence[str]) -> str:
    """The episode worth drawing: an `spo` strategy if one ran, else the non-baseline
    strategy that kept the deepest cache on average (the most to see)."""
    kinds = {str(s.get("label")): s.get("kind") for s in results.manifest.get("strategies", [])}
    strategies = results.strategies
    spo = [s for s in strategies if kinds.get(s, s) == "spo"]
    if spo:
        return spo[0]
    others = [s for s in strategies if s not in baselines] or list(strategies)
    depth = results.tick_mean("cache_depth")
    return max(others, key=lambda s: (depth.get(s, 0.0), -others.index(s)))


Plan = list[tuple[str, str, Any]]  # (file name, caption, draw function)
#: The tick columns each trace figure draws: a figure reads these of one sweep point
#: when it is drawn, so the report never holds a sweep's whole trace (design.md §6.4).
TRACE_COLUMNS = {
    "horizon_k": ["strategy", "replicate", "t_s", "horizon_k"],
    "tracking_error": ["strategy", "replicate", "tick", "t_s", "e_t", "miss"],
    "staleness_cdf": ["strategy", "executed", "staleness_ms"],
    "timeline": [
        "strategy", "replicate", "tick", "t_s", "executed", "cache_depth", "miss", "outage",
    ],
}  # fmt: skip
FIGURE_ORDER = [
    "horizon_k", "tracking_error", "idle", "discarded", "tradeoff", "staleness_cdf",
    "timeline", "sweep", "sweep_paired", "model_accuracy",
]  # fmt: skip


def _trace_plan(results: Results, baselines: Sequence[str], colours: dict[str, Any]) -> Plan:
    """Figures from the per-tick trace of the first sweep point."""
    strategies = results.strategies
    point = results.points[0]
    where = f"sweep point {results.point_label(point)}" if len(results.points) > 1 else "the run"
    eps = results.episodes[results.episodes["point"] == point]
    epsilon = {str(k): float(v) for k, v in eps.groupby("strategy")["epsilon_base"].first().items()}
    timeline = timeline_strategy(results, baselines)

    def trace(name: str, strategy: str | None = None) -> pd.DataFrame:
        return results.trace(TRACE_COLUMNS[name], point, strategy)

    return [
        ("horizon_k", f"Horizon K over time ({where}).",
         lambda: traces.horizon_figure(trace("horizon_k"), strategies, colours)),
        ("tracking_error", f"Verifier error e_t with ε_base, misses as crosses ({where}).",
         lambda: traces.tracking_figure(trace("tracking_error"), strategies, colours, epsilon)),
        ("staleness_cdf", f"Staleness of executed actions ({where}).",
         lambda: traces.staleness_figure(trace("staleness_cdf"), strategies, colours)),
        ("timeline", f"One episode of {timeline} ({where}).",
         lambda: traces.timeline_figure(
             trace("timeline", timeline), timeline, colours[timeline])),
    ]  # fmt: skip


def _estimate_plan(
    results: Results, table: pd.DataFrame, success: pd.DataFrame, colours: dict[str, Any]
) -> Plan:
    """Figures from the estimate tables (every sweep point)."""
    strategies = results.strategies
    labels = point_names(results)
    key = sweep_key(results)
    point = results.points[0]
    where = f" (sweep point {results.point_label(point)})" if len(results.points) > 1 else ""
    plan: Plan = [
        ("idle", f"Idle time per strategy.{key}",
         lambda: metric_figure(table, "idle_s", strategies, labels, colours)),
        ("discarded", f"Discarded predicted steps per strategy.{key}",
         lambda: metric_figure(table, "pred_discarded", strategies, labels, colours)),
        ("tradeoff", f"Idle time against discarded predictions{where}.",
         lambda: tradeoff_figure(table, point, strategies, colours)),
    ]  # fmt: skip
    if len(results.points) > 1:
        plan += _sweep_plan(results, table, success, colours)
    name, sizes, numeric = sweep_axis(results)
    if name == accuracy.NOISE_PATH and numeric:
        plan.append(("model_accuracy", _accuracy_caption(results),
                     lambda: _accuracy(results, sizes, colours)))  # fmt: skip
    return plan


def _sweep_plan(
    results: Results, table: pd.DataFrame, success: pd.DataFrame, colours: dict[str, Any]
) -> Plan:
    """The sweep's two figures: every metric along the axis, and its change from the
    first point, replicate by replicate (design.md §6.6)."""
    key = sweep_key(results)
    both = pd.concat([table, success_as_metric(success)], ignore_index=True)
    diffs = sweep_differences(results)
    paired = (
        "Every metric's change from the first sweep point, per strategy: the mean over "
        f"replicates r of x(point, r) − x(first point, r). "
        f"{pairing(results.scenario.get('seeding'))}{key}"
    )
    return [
        ("sweep", f"Every metric across the sweep, one line per strategy.{key}",
         lambda: sweep_figure(both, results, colours)),
        ("sweep_paired", paired, lambda: sweep_figure(diffs, results, colours, paired=True)),
    ]  # fmt: skip


def sweep_differences(results: Results) -> pd.DataFrame:
    """The sweep figure's metrics, each point against the first (``sweep_pairs``)."""
    seed = results.manifest.get("seed")
    return first_point_differences(
        results.episodes, results.strategies, results.points, SWEPT,
        seed if isinstance(seed, int) else 0,
    )  # fmt: skip


def _accuracy(results: Results, sizes: dict[int, float], colours: dict[str, Any]) -> Any:
    seed = results.manifest.get("seed")
    table = accuracy.accuracy_table(
        results.episodes, results.strategies, results.points, seed if isinstance(seed, int) else 0
    )
    return accuracy.accuracy_figure(table, sizes, _epsilon(results), results.strategies, colours)


def _epsilon(results: Results) -> float:
    """The run's ε when every episode used the same one, else NaN (x stays in W units)."""
    values = results.episodes["epsilon_base"].dropna().unique()
    return float(values[0]) if len(values) == 1 else float("nan")


def _accuracy_caption(results: Results) -> str:
    epsilon = _epsilon(results)
    unit = f"ε = {epsilon:.3g}" if np.isfinite(epsilon) else "W units"
    return (
        "Idle time, discarded predictions per executed step, hit rate and the largest object "
        f"deviation against the degraded oracle's error per world-model step ({unit})."
    )


def write_figures(
    results: Results,
    table: pd.DataFrame,
    success: pd.DataFrame,
    baselines: Sequence[str],
    out: Path,
) -> list[FigureFile]:
    """Render every figure of the report into ``out`` (the figures folder), in
    :data:`FIGURE_ORDER`."""
    if not results.strategies:
        return []
    colours = pl.palette(results.strategies)
    plan = _trace_plan(results, baselines, colours)
    plan += _estimate_plan(results, table, success, colours)
    plan.sort(key=lambda item: FIGURE_ORDER.index(item[0]))
    files = []
    with pl.style():
        for name, caption, draw in plan:
            files.append(FigureFile(pl.save(draw(), out / f"{name}.png"), caption))
    return files
