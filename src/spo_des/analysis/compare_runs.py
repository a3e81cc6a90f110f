"""Two runs of one scenario on the same seeds, compared episode by episode.

A change to the simulator that is not byte-identical (a quiescent hold, design.md
§4.9) is judged by what it does to the results: each episode of run B is paired with
the episode of run A that has the same key, and for each metric the mean paired
difference (B − A) gets a bootstrap interval per sweep point and strategy. The report
also says whether B's mean lies inside A's own interval of the mean, which is how
the result table would show the change.

``python -m spo_des.analysis.compare_runs RUN_A RUN_B`` prints the table.
"""

from __future__ import annotations

import sys
from pathlib import Path

import numpy as np
import pandas as pd

from spo_des.analysis.load import load
from spo_des.analysis.stats import bootstrap_ci, stream_seed

METRICS = ("success", "sim_time_s", "idle_s", "hit_rate", "pred_discarded")
KEY = ["point_label", "strategy", "replicate", "robot"]  # a fleet: robot r against robot r
SEED = 0


def compare_runs(run_a: Path, run_b: Path, metrics: tuple[str, ...] = METRICS) -> pd.DataFrame:
    """One row per (sweep point, strategy, metric): A's mean and interval, B's mean,
    the mean paired difference B − A and its interval, and the verdicts."""
    a, b = load(run_a).episodes, load(run_b).episodes
    pairs = a.merge(b, on=KEY, suffixes=("_a", "_b"), validate="one_to_one")
    if len(pairs) != len(a) or len(pairs) != len(b):
        raise ValueError(f"the runs hold {len(a)} and {len(b)} episodes, {len(pairs)} paired")
    rows = []
    for (point, strategy), group in pairs.groupby(["point_label", "strategy"], sort=False):
        for metric in metrics:
            x = group[f"{metric}_a"].to_numpy(dtype=np.float64)
            y = group[f"{metric}_b"].to_numpy(dtype=np.float64)
            mean_a = bootstrap_ci(x, stream_seed(SEED, point, strategy, metric, "a"))
            diff = bootstrap_ci(y - x, stream_seed(SEED, point, strategy, metric, "diff"))
            mean_b = float(np.nanmean(y)) if np.isfinite(y).any() else float("nan")
            rows.append(
                {
                    "point": point,
                    "strategy": strategy,
                    "metric": metric,
                    "n": int(np.isfinite(x - y).sum()),
                    "mean_a": mean_a.value,
                    "a_low": mean_a.low,
                    "a_high": mean_a.high,
                    "mean_b": mean_b,
                    "diff": diff.value,
                    "diff_low": diff.low,
                    "diff_high": diff.high,
                    # 0 outside the paired interval: the change moved this metric
                    "paired_moved": bool(diff.low > 0 or diff.high < 0),
                    # B's mean outside A's interval: the result table would show it
                    "table_moved": bool(mean_b < mean_a.low or mean_b > mean_a.high),
                }
            )
    return pd.DataFrame(rows)


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python -m spo_des.analysis.compare_runs RUN_A RUN_B", file=sys.stderr)
        return 2
    table = compare_runs(Path(argv[0]), Path(argv[1]))
    with pd.option_context("display.width", 200, "display.max_rows", 500):
        print(table.to_string(index=False, float_format=lambda v: f"{v:.4g}"))
    print(
        f"\n{int(table.paired_moved.sum())} of {len(table)} paired differences exclude 0;"
        f" {int(table.table_moved.sum())} means of B lie outside A's interval"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
