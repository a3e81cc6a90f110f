"""The model-accuracy figure: what each strategy pays as the world model's error grows.

Drawn for a sweep of ``model.prediction_noise.size`` (the degraded oracle, design.md
§4.8). The x axis is the error of one world-model step in units of the run's ε, so 1 is
an error as large as the tube; each panel is a mean with its 95% bootstrap band.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np
import pandas as pd

from spo_des.analysis import stats
from spo_des.analysis.crossings import Question, Shift, crossing_table
from spo_des.analysis.load import Results, with_derived

#: The swept field that makes a run a model-accuracy sweep.
NOISE_PATH = "model.prediction_noise.size"
#: (column, axis label) of the four panels.
PANELS = (
    ("idle_s", "idle time (s)"),
    ("discarded_per_step", "discarded per executed step"),
    ("hit_rate", "cache hit rate"),
    ("dev_obj_max_m", "max object deviation (m)"),
)


def _questions() -> tuple[Question | Shift, ...]:
    """Where each verified strategy's idle advantage over blocking halves and where it
    idles more than blocking; where NFTC's discards per executed step pass SPO's; how
    much further spo_uncertain's two crossings lie than spo's (paired, design.md §3.12)."""
    verified = [
        q
        for s in ("spo", "spo_uncertain", "spo_pipelined", "nftc")
        for q in (
            Question(
                f"{s}'s idle advantage over blocking halves", "blocking", s, "idle_s", 0.5, True
            ),
            Question(f"{s} idles more than blocking", "blocking", s, "idle_s", 0.0, False),
        )
    ]
    waste = Question(
        "nftc's discards per step pass spo's", "nftc", "spo", "discarded_per_step", 0, False
    )
    by_name = {q.name: q for q in verified}
    shifts = tuple(
        Shift(
            f"spo_uncertain's point minus spo's: {what}",
            by_name[f"spo_uncertain{suffix}"],
            by_name[f"spo{suffix}"],
        )
        for what, suffix in (
            ("the advantage halves", "'s idle advantage over blocking halves"),
            ("it idles more than blocking", " idles more than blocking"),
        )
    )
    return (*verified, waste, *shifts)


#: The crossing points docs/strategies.md reads off a model-accuracy sweep.
QUESTIONS = _questions()


def noise_sizes(results: Results) -> dict[int, float]:
    """Each point's prediction-noise size, when the run sweeps that alone; else empty."""
    sizes = {}
    for point in results.manifest.get("points", []):
        values = point.get("values", {})
        size = values.get(NOISE_PATH)
        if set(values) != {NOISE_PATH} or not isinstance(size, (int, float)):
            return {}
        sizes[int(point["index"])] = float(size)
    return sizes if len(sizes) > 1 else {}


def crossings(results: Results, seed: int) -> pd.DataFrame:
    """The crossing points of a model-accuracy sweep, in units of ε (W units when the
    episodes used different ε), with bootstrap intervals over replicates."""
    sizes = noise_sizes(results)
    eps = results.episodes["epsilon_base"].dropna().unique()
    scale = float(eps[0]) if len(eps) == 1 and eps[0] > 0 else 1.0
    xs = {point: size / scale for point, size in sizes.items()}
    table = crossing_table(results.episodes, xs, QUESTIONS, seed)
    return table.assign(unit="ε" if scale != 1.0 else "W units")


def accuracy_table(
    episodes: pd.DataFrame, strategies: Sequence[str], points: Sequence[int], seed: int
) -> pd.DataFrame:
    """Mean and 95% bootstrap CI of each panel's column, per point and strategy."""
    frame = with_derived(episodes) if "discarded_per_step" not in episodes else episodes
    rows = []
    for point in points:
        for strategy in strategies:
            group = frame[(frame["point"] == point) & (frame["strategy"] == strategy)]
            for column, _ in PANELS:
                rng = stats.stream_seed(seed, "accuracy", point, strategy, column)
                est = stats.bootstrap_ci(group[column].to_numpy(dtype=float), rng)
                rows.append((point, strategy, column, est.value, est.low, est.high))
    return pd.DataFrame(rows, columns=["point", "strategy", "metric", "mean", "ci_low", "ci_high"])


def accuracy_figure(
    table: pd.DataFrame,
    sizes: Mapping[int, float],
    epsilon: float,
    strategies: Sequence[str],
    colours: Mapping[str, Any],
) -> Any:
    """Four panels against the model error (``sizes``: each point's size, W units)."""
    from matplotlib.figure import Figure

    scale = epsilon if np.isfinite(epsilon) and epsilon > 0 else 1.0
    unit = "ε" if scale != 1.0 else "W units"
    fig = Figure(figsize=(7.0, 5.6), layout="constrained")
    axes = fig.subplots(2, 2, sharex=True).ravel()
    for ax, (column, label) in zip(axes, PANELS, strict=True):
        rows = table[table["metric"] == column]
        for strategy in strategies:
            own = rows[rows["strategy"] == strategy].copy()
            own["x"] = own["point"].map(sizes) / scale
            own = own.dropna(subset=["x"]).sort_values("x")
            colour = colours[strategy]
            ax.plot(own["x"], own["mean"], "o-", ms=4, color=colour, label=strategy)
            ax.fill_between(own["x"], own["ci_low"], own["ci_high"], color=colour, alpha=0.18, lw=0)
        ax.axvline(1.0 if scale != 1.0 else np.nan, color="0.5", lw=0.8, ls=":")
        ax.set_ylabel(label)
        if column == "discarded_per_step":  # from a fraction of a step to hundreds
            ax.set_yscale("symlog", linthresh=0.1)
            ax.set_ylim(bottom=0.0)
    for ax in axes[-2:]:
        ax.set_xlabel(f"model error per world-model step ({unit})")
    handles, labels = axes[0].get_legend_handles_labels()
    fig.legend(handles, labels, loc="outside lower center", ncols=len(labels), fontsize="small")
    fig.suptitle("What a less accurate world model costs (mean, 95% CI)", fontweight="bold")
    return fig
