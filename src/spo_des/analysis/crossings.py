"""Where a sweep's curves cross, with a bootstrap interval over replicates.

A crossing is read off a difference curve along the sweep axis: per replicate r and
point, ``d(x, r) = metric(a, x, r) − metric(b, x, r)`` (the two strategies of one
replicate share their scene, design.md §6.3); its mean over replicates ``d(x)``; the
first x where ``d(x)`` reaches a level, by linear interpolation between the two points
around it. The level is absolute (0: where a overtakes b) or a share of ``d`` at the
first point (0.5: where a's advantage has halved). The interval resamples whole
replicates, every point at once, so under ``seeding: shared`` each resample keeps the
pairing along the axis (design.md §6.6); a resample whose curve never reaches the level
gives no crossing, and the share of resamples that do is reported beside the interval.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import NamedTuple

import numpy as np
import numpy.typing as npt
import pandas as pd

from spo_des.analysis import stats

FloatArray = npt.NDArray[np.float64]


class Crossing(NamedTuple):
    """A crossing point with its 95% percentile interval."""

    value: float  # NaN when the mean curve never reaches the level
    low: float
    high: float
    n: int  # replicates present at every point
    crossed: float  # share of the resamples whose curve reaches the level


class Question(NamedTuple):
    """One crossing to read: where does ``d = metric(a) − metric(b)`` reach the level?"""

    name: str
    a: str
    b: str
    metric: str
    level: float
    relative: bool  # level × d at the first point


def first_crossing(xs: FloatArray, ys: FloatArray, level: float) -> float:
    """The smallest x where ``ys`` reaches ``level`` from the first point's side, by
    linear interpolation; NaN when it never does (or starts there)."""
    gap = ys - level
    if not np.isfinite(gap[0]) or gap[0] == 0:
        return float("nan")
    side = np.sign(gap[0])
    for i in range(1, len(xs)):
        if not np.isfinite(gap[i]):
            continue
        if np.sign(gap[i]) != side:
            before = i - 1
            while not np.isfinite(gap[before]):
                before -= 1
            share = gap[before] / (gap[before] - gap[i])
            return float(xs[before] + share * (xs[i] - xs[before]))
    return float("nan")


def difference_matrix(
    episodes: pd.DataFrame, points: Sequence[int], question: Question
) -> FloatArray:
    """``d(x, r)`` as replicates × points, over the replicates every point has for both."""
    own = episodes[episodes["robot"] == 0] if "robot" in episodes else episodes
    columns = []
    for point in points:
        at = own[own["point"] == point]
        a = at[at["strategy"] == question.a].set_index("replicate")[question.metric]
        b = at[at["strategy"] == question.b].set_index("replicate")[question.metric]
        columns.append((a.astype(float) - b.astype(float)).rename(point))
    frame = pd.concat(columns, axis=1).dropna(how="any", subset=None).sort_index()
    return frame.to_numpy(dtype=np.float64)


def _crossing_of(xs: FloatArray, rows: FloatArray, question: Question) -> float:
    curve = np.mean(rows, axis=0)
    level = question.level * curve[0] if question.relative else question.level
    return first_crossing(xs, curve, level)


def crossing_point(
    episodes: pd.DataFrame, xs: Mapping[int, float], question: Question, seed: int
) -> Crossing:
    """The question's crossing along the sweep (``xs``: each point's x), with its
    interval from ``stats.N_RESAMPLES`` resamples of whole replicates."""
    points = sorted(xs, key=lambda p: xs[p])
    x = np.array([xs[p] for p in points], dtype=np.float64)
    matrix = difference_matrix(episodes, points, question)
    n = int(matrix.shape[0])
    if n == 0:
        return Crossing(float("nan"), float("nan"), float("nan"), 0, float("nan"))
    value = _crossing_of(x, matrix, question)
    rng = stats.stream_seed(seed, "crossing", question.name)
    picks = rng.integers(0, n, size=(stats.N_RESAMPLES, n))
    resampled = np.array([_crossing_of(x, matrix[pick], question) for pick in picks])
    finite = resampled[np.isfinite(resampled)]
    if finite.size == 0:
        return Crossing(value, float("nan"), float("nan"), n, 0.0)
    low, high = np.quantile(finite, [0.025, 0.975])
    return Crossing(value, float(low), float(high), n, float(finite.size / resampled.size))


class Shift(NamedTuple):
    """How far one crossing lies beyond another: ``first``'s point minus ``second``'s,
    both read on the same resamples of whole replicates (a paired difference)."""

    name: str
    first: Question
    second: Question


def crossing_shift(
    episodes: pd.DataFrame, xs: Mapping[int, float], shift: Shift, seed: int
) -> Crossing:
    """``shift``'s difference of crossing points, with its 95% interval over the
    resamples in which both curves reach their level (``crossed`` is their share)."""
    points = sorted(xs, key=lambda p: xs[p])
    x = np.array([xs[p] for p in points], dtype=np.float64)
    first = difference_matrix(episodes, points, shift.first)
    second = difference_matrix(episodes, points, shift.second)
    n = int(min(first.shape[0], second.shape[0]))
    if n == 0 or first.shape[0] != second.shape[0]:
        return Crossing(float("nan"), float("nan"), float("nan"), n, float("nan"))
    value = _crossing_of(x, first, shift.first) - _crossing_of(x, second, shift.second)
    rng = stats.stream_seed(seed, "crossing", shift.name)
    picks = rng.integers(0, n, size=(stats.N_RESAMPLES, n))
    resampled = np.array(
        [
            _crossing_of(x, first[pick], shift.first) - _crossing_of(x, second[pick], shift.second)
            for pick in picks
        ]
    )
    finite = resampled[np.isfinite(resampled)]
    if finite.size == 0:
        return Crossing(value, float("nan"), float("nan"), n, 0.0)
    low, high = np.quantile(finite, [0.025, 0.975])
    return Crossing(value, float(low), float(high), n, float(finite.size / resampled.size))


def crossing_table(
    episodes: pd.DataFrame,
    xs: Mapping[int, float],
    questions: Sequence[Question | Shift],
    seed: int,
) -> pd.DataFrame:
    """One row per question (or shift) whose strategies ran."""
    ran = set(episodes["strategy"])
    rows = []
    for question in questions:
        if isinstance(question, Shift):
            needed = {question.first.a, question.first.b, question.second.a, question.second.b}
            if needed <= ran:
                found = crossing_shift(episodes, xs, question, seed)
                rows.append({"question": question.name, **found._asdict()})
        elif {question.a, question.b} <= ran:
            found = crossing_point(episodes, xs, question, seed)
            rows.append({"question": question.name, **found._asdict()})
    return pd.DataFrame(rows, columns=["question", *Crossing._fields])


#: What the report says under the crossing table.
PARAGRAPH = (
    "Where two curves along the sweep cross: per replicate, the difference of the two "
    "strategies' metric at each point; its mean over replicates; the first point at "
    "which the mean reaches the level (0, or half its value at the first point), "
    "interpolated linearly between sweep points. The interval is the 95% percentile "
    "interval over resamples of whole replicates; 'crossed' is the share of resamples "
    "whose curve reaches the level at all. An interval wider than the spacing of the "
    "sweep's points says that more replicates are needed; with few replicates (n) the "
    "bootstrap understates the uncertainty, since few distinct resamples exist."
)


def crossing_display(table: pd.DataFrame) -> pd.DataFrame:
    """The crossing table as the report prints it."""
    rows = []
    for r in table.to_dict("records"):
        value, low, high = r["value"], r["low"], r["high"]
        unit = f" {r['unit']}" if "unit" in r else ""
        at = "not reached" if not np.isfinite(value) else f"{value:.3g}{unit}"
        ci = "—" if not np.isfinite(low) else f"[{low:.3g}, {high:.3g}]"
        crossed = "—" if not np.isfinite(r["crossed"]) else f"{100 * r['crossed']:.0f}%"
        rows.append(
            {"crossing": r["question"], "at": at, "95% CI": ci, "n": str(r["n"]),
             "crossed": crossed}
        )  # fmt: skip
    return pd.DataFrame(rows, columns=["crossing", "at", "95% CI", "n", "crossed"])
