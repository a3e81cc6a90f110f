"""Estimate and paired tables on small constructed episode frames."""

from __future__ import annotations

import numpy as np
import pandas as pd
import pytest

from spo_des.analysis import tables

IDLE_S = {"blocking": [4.0, 5.0, 6.0, 5.0, 4.5], "spo": [1.0, 2.0, 1.5, 1.0, 2.5]}


def _episodes() -> pd.DataFrame:
    """Five replicates of two strategies; only the columns the tables read vary."""
    rows = []
    for strategy, idle in IDLE_S.items():
        for replicate, idle_s in enumerate(idle):
            row: dict[str, object] = {m.column: 1.0 for m in tables.METRICS}
            row |= {"point": 0, "strategy": strategy, "replicate": replicate, "idle_s": idle_s}
            row |= {"success": replicate != 4, "subgoals_done": 3, "subgoals_total": 3}
            rows.append(row)
    return pd.DataFrame(rows)


def test_metric_table_means_and_counts() -> None:
    table = tables.metric_table(_episodes(), ["blocking", "spo"], [0], seed=1)
    idle = table[table["metric"] == "idle_s"].set_index("strategy")
    assert idle["mean"].to_dict() == {"blocking": 4.9, "spo": 1.6}
    assert idle["n"].to_dict() == {"blocking": 5, "spo": 5}
    assert (idle["ci_low"] <= idle["mean"]).all() and (idle["mean"] <= idle["ci_high"]).all()
    constant = table[table["metric"] == "e_max"]
    assert constant[["mean", "ci_low", "ci_high"]].to_numpy().tolist() == [[1.0, 1.0, 1.0]] * 2


def test_success_table_uses_wilson() -> None:
    table = tables.success_table(_episodes(), ["spo"], [0], seed=1)
    row = table.iloc[0]
    assert (row["n"], row["successes"], row["success_rate"]) == (5, 4, 0.8)
    assert row["success_low"] == pytest.approx(0.37553, abs=1e-5)
    assert row["success_high"] == pytest.approx(0.96378, abs=1e-5)


def test_paired_table_sign_size_and_sentence() -> None:
    table = tables.paired_table(_episodes(), ["blocking", "spo"], [0], ["blocking"], seed=1)
    assert set(table["strategy"]) == {"spo"} and len(table) == len(tables.METRICS)
    idle = table[table["metric"] == "idle_s"].iloc[0]
    diffs = np.subtract(IDLE_S["spo"], IDLE_S["blocking"])
    assert idle["n_pairs"] == 5
    assert idle["median_diff"] == float(np.median(diffs)) == -3.0
    assert idle["diff_high"] < 0
    assert idle["rel_change"] == pytest.approx(1.6 / 4.9 - 1)
    assert idle["p_value"] == 0.0625  # exact Wilcoxon, 5 pairs all one sign
    assert idle["sentence"] == (
        "spo's idle time was 67% lower than blocking's (better); with this many replicates "
        "it could be chance (adjusted p = 0.062)"
        "."
    )
    same = table[table["metric"] == "e_max"].iloc[0]
    assert same["sentence"] == "spo and blocking did not differ in max tracking error."


def test_a_fleets_robots_pair_robot_by_robot() -> None:
    two = pd.concat([_episodes().assign(robot=0), _episodes().assign(robot=1)])
    table = tables.paired_table(two, ["blocking", "spo"], [0], ["blocking"], seed=1)
    idle = table[table["metric"] == "idle_s"].iloc[0]
    assert idle["n_pairs"] == 10  # 5 replicates × 2 robots, not every robot × every robot
    assert idle["median_diff"] == -3.0


def test_a_missing_baseline_gives_no_comparison() -> None:
    table = tables.paired_table(_episodes(), ["blocking", "spo"], [0], ["nftc"], seed=1)
    assert table.empty
