"""Crossing points along a sweep, with their bootstrap interval over replicates."""

import math

import numpy as np
import pandas as pd
import pytest

from spo_des.analysis.crossings import (
    Question,
    Shift,
    crossing_point,
    crossing_shift,
    crossing_table,
    first_crossing,
)

XS = {0: 0.0, 1: 1.0, 2: 2.0, 3: 3.0}


def test_first_crossing_interpolates_between_the_two_points_around_it() -> None:
    xs = np.array([0.0, 1.0, 2.0, 3.0])
    assert first_crossing(xs, np.array([4.0, 3.0, 1.0, -1.0]), 2.0) == 1.5
    assert first_crossing(xs, np.array([-1.0, -0.5, 1.5, 2.0]), 0.0) == 1.25  # from below
    assert first_crossing(xs, np.array([4.0, np.nan, 0.0, -2.0]), 2.0) == 1.0  # skips a gap
    assert math.isnan(first_crossing(xs, np.array([4.0, 3.0, 3.5, 5.0]), 2.0))  # never
    assert math.isnan(first_crossing(xs, np.array([2.0, 1.0, 0.0, 0.0]), 2.0))  # starts there


def _episodes(advantages: list[list[float]]) -> pd.DataFrame:
    """Blocking idles 50 s everywhere; replicate r of spo idles 50 − advantages[r][point]."""
    rows = []
    for replicate, advantage in enumerate(advantages):
        for point, a in enumerate(advantage):
            rows += [
                {"point": point, "strategy": "blocking", "replicate": replicate, "robot": 0,
                 "idle_s": 50.0},
                {"point": point, "strategy": "spo", "replicate": replicate, "robot": 0,
                 "idle_s": 50.0 - a},
            ]  # fmt: skip
    return pd.DataFrame(rows)


HALVES = Question("halves", "blocking", "spo", "idle_s", 0.5, True)
OVERTAKES = Question("overtakes", "blocking", "spo", "idle_s", 0.0, False)


def test_identical_replicates_give_a_point_interval() -> None:
    episodes = _episodes([[40.0, 30.0, 10.0, -10.0]] * 5)
    halved = crossing_point(episodes, XS, HALVES, seed=0)
    assert (halved.value, halved.low, halved.high, halved.n, halved.crossed) == (
        1.5, 1.5, 1.5, 5, 1.0,
    )  # fmt: skip
    assert crossing_point(episodes, XS, OVERTAKES, seed=0).value == 2.5


def test_the_interval_spans_the_replicates_own_crossings() -> None:
    """Two kinds of scene halve their advantage at 1 and at 1.5: the mean curve halves
    between them, and the resamples spread between the two."""
    early, late = [40.0, 20.0, 0.0, -10.0], [40.0, 30.0, 10.0, -10.0]
    episodes = _episodes([early, late] * 4)
    found = crossing_point(episodes, XS, HALVES, seed=3)
    assert found.value == pytest.approx(1.25)  # the mean curve 40, 25, 5 reaches 20 at 1.25
    assert 1.0 <= found.low < found.value < found.high <= 1.5
    assert found.crossed == 1.0
    again = crossing_point(episodes, XS, HALVES, seed=3)
    assert again == found  # seeded: the same interval every time


def test_a_curve_that_never_reaches_its_level_and_a_missing_strategy() -> None:
    episodes = _episodes([[40.0, 35.0, 30.0, 25.0]] * 3)
    table = crossing_table(
        episodes, XS, [HALVES, OVERTAKES, Question("x", "nftc", "spo", "idle_s", 0, False)], 0
    )
    assert list(table["question"]) == ["halves", "overtakes"]  # nftc did not run
    assert table["value"].isna().all() and (table["crossed"] == 0).all()


def _with(episodes: pd.DataFrame, label: str, advantages: list[list[float]]) -> pd.DataFrame:
    """``episodes`` and a strategy ``label`` whose replicate r idles 50 − advantages[r][p]."""
    other = _episodes(advantages)
    other = other[other["strategy"] == "spo"].assign(strategy=label)
    return pd.concat([episodes, other], ignore_index=True)


def test_a_shift_is_the_paired_difference_of_two_crossings() -> None:
    """Read on the same resamples: a strategy that copies spo replicate by replicate is
    shifted by exactly 0, though each crossing alone spreads with the scenes; one whose
    every replicate halves at 7/3 against spo's 1.5 is shifted by 5/6."""
    early, late = [40.0, 20.0, 0.0, -10.0], [40.0, 30.0, 10.0, -10.0]
    episodes = _with(_episodes([early, late] * 4), "copy", [early, late] * 4)
    copy = Question("c", "blocking", "copy", "idle_s", 0.5, True)
    found = crossing_shift(episodes, XS, Shift("copy − spo", copy, HALVES), seed=3)
    own = crossing_point(episodes, XS, copy, seed=3)
    assert own.high - own.low > 0.1
    assert (found.value, found.low, found.high, found.n, found.crossed) == (0, 0, 0, 8, 1.0)

    same = _with(_episodes([late] * 5), "later", [[40.0, 30.0, 25.0, 10.0]] * 5)
    later = Question("l", "blocking", "later", "idle_s", 0.5, True)
    shift = Shift("later − spo", later, HALVES)
    table = crossing_table(same, XS, [shift, HALVES], seed=0)
    assert list(table["question"]) == ["later − spo", "halves"]
    assert table["value"].iloc[0] == pytest.approx(7 / 3 - 1.5)
    assert table["low"].iloc[0] == pytest.approx(7 / 3 - 1.5)
