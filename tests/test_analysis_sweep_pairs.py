"""A sweep's points against the first, replicate by replicate (and robot by robot)."""

import pandas as pd
import pytest

from spo_des.analysis.sweep_pairs import first_point_differences


def _rows() -> pd.DataFrame:
    rows = []
    for replicate in range(4):
        base = 10.0 + 3 * replicate  # scene-to-scene spread the pairing removes
        rows.append(
            {
                "point": 0,
                "strategy": "spo",
                "replicate": replicate,
                "robot": 0,
                "idle_s": base,
                "success": True,
            }
        )
        for robot in (0, 1):  # point 1 is a larger fleet: robot 1 has no partner at 0
            rows.append(
                {
                    "point": 1,
                    "strategy": "spo",
                    "replicate": replicate,
                    "robot": robot,
                    "idle_s": base + 2.0 if robot == 0 else 99.0,
                    "success": replicate != 0,
                }
            )
    return pd.DataFrame(rows)  # fmt: skip


def test_each_episode_pairs_with_its_replicate_and_robot_at_the_first_point() -> None:
    table = first_point_differences(_rows(), ["spo"], [0, 1], ["idle_s", "success_rate"], 0)
    row = table.set_index(["point", "metric"])
    # every pair differs by exactly 2 s: the spread across replicates is gone
    assert tuple(row.loc[(1, "idle_s"), ["n", "mean", "ci_low", "ci_high"]]) == (4, 2, 2, 2)
    assert row.loc[(1, "success_rate"), "mean"] == pytest.approx(-0.25)  # one of 4 lost
    assert row.loc[(1, "success_rate"), "ci_low"] < 0 <= row.loc[(1, "success_rate"), "ci_high"]
    first = row.loc[0]
    assert (first[["mean", "ci_low", "ci_high"]] == 0).all().all()


def test_a_replicate_missing_at_a_point_drops_out_of_its_pairs() -> None:
    rows = _rows()
    rows = rows[~((rows["point"] == 1) & (rows["replicate"] == 3))]
    table = first_point_differences(rows, ["spo"], [0, 1], ["idle_s"], 0)
    assert table.set_index("point").loc[1, "n"] == 3
