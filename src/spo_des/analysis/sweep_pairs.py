"""A sweep read along its axis: each point against the first, replicate by replicate.

Under ``seeding: shared`` (the default, design.md §6.3) replicate r of every sweep point
replays the same scene, link delays, outages and drift, so ``x(point, r) − x(first, r)``
is the swept field's effect on that scene alone; the mean of these differences over r
carries a percentile-bootstrap interval over replicates (design.md §6.6). Under
``seeding: per_point`` the points are independent, and the same numbers are an unpaired
estimate of the difference of means: still sound, only wider.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pandas as pd

from spo_des.analysis import stats

COLUMNS = ["point", "strategy", "metric", "n", "mean", "ci_low", "ci_high"]

#: An episode of a point pairs with the first point's of the same replicate and robot: a
#: fleet's robot r keeps its streams at every point (design.md §6.3), and the robots a
#: larger fleet adds have no partner.
PAIR_KEY = ["replicate", "robot"]

#: The metric the sweep figures call ``success_rate`` is the mean of this episode column.
SOURCE = {"success_rate": "success"}


def first_point_differences(
    episodes: pd.DataFrame,
    strategies: Sequence[str],
    points: Sequence[int],
    metrics: Sequence[str],
    seed: int,
) -> pd.DataFrame:
    """Per point, strategy and metric: the mean over replicates of ``x(point, r) −
    x(first point, r)`` with its 95% interval, over the replicates (and robots) both
    points have.

    In the shape of the metric table (``mean``, ``ci_low``, ``ci_high``), so the sweep
    figure draws either; the first point's row is 0 by construction.
    """
    rows = []
    first = points[0] if points else 0
    for strategy in strategies:
        own = episodes[episodes["strategy"] == strategy]
        base = own[own["point"] == first].set_index(PAIR_KEY)
        for point in points:
            at = own[own["point"] == point].set_index(PAIR_KEY)
            common = base.index.intersection(at.index)
            for metric in metrics:
                column = SOURCE.get(metric, metric)
                diff = at.loc[common, column].astype(float) - base.loc[common, column].astype(float)
                rng = stats.stream_seed(seed, "vs_first", point, strategy, metric)
                est = stats.bootstrap_ci(diff.to_numpy(), rng)
                rows.append(
                    {
                        "point": point,
                        "strategy": strategy,
                        "metric": metric,
                        "n": int(np.isfinite(diff.to_numpy()).sum()),
                        "mean": est.value,
                        "ci_low": est.low,
                        "ci_high": est.high,
                    }
                )
    return pd.DataFrame(rows, columns=COLUMNS)


def pairing(seeding: object) -> str:
    """How the differences pair, for a caption: by scene, or (per-point streams) not."""
    if seeding == "per_point" or seeding is None:
        return (
            "The points draw their own streams (seeding: per_point), so replicate r of two "
            "points are different scenes: an unpaired difference of means."
        )
    return (
        "Replicate r of every point replays the same scene, links and drift (seeding: "
        "shared), so each difference is the swept field's effect on one scene."
    )
