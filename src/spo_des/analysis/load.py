"""Reading a run folder into pandas, and checking it is complete.

The analysis reads result files only: the resolved scenario, the manifest and the
parquet tables whose columns `spo_des.core.results` defines. A table that is absent
(no ticks recorded, nothing failed) loads as an empty frame with the right columns,
so every later step can assume the columns exist.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pandas as pd
import pyarrow as pa
import pyarrow.compute as pc
import pyarrow.parquet as pq
import yaml

from spo_des.core.results import EPISODE_KEY, EPISODE_SCHEMA, FAILURE_SCHEMA, TICK_SCHEMA


@dataclass(frozen=True)
class Results:
    """Everything a run folder holds, as frames and plain dicts."""

    run_dir: Path
    episodes: pd.DataFrame
    ticks: pd.DataFrame
    failures: pd.DataFrame
    scenario: dict[str, Any]
    manifest: dict[str, Any]
    missing: pd.DataFrame = field(repr=False)

    @property
    def strategies(self) -> list[str]:
        """Strategy labels in the order the manifest lists them."""
        return ordered_strategies(self.manifest, self.episodes)

    @property
    def points(self) -> list[int]:
        """Sweep point indices in manifest order."""
        listed = [int(p["index"]) for p in self.manifest.get("points", []) if "index" in p]
        seen = sorted(set(self.episodes["point"].astype(int)) - set(listed))
        return listed + seen if listed else seen or [0]

    def trace(
        self, columns: list[str], point: int | None = None, strategy: str | None = None
    ) -> pd.DataFrame:
        """Some columns of ``ticks.parquet`` (schema order), of one sweep point and
        strategy when given: the figures read what they draw, not the whole trace."""
        return read_ticks(self.run_dir, columns, point, strategy)

    def tick_mean(self, column: str) -> dict[str, float]:
        """The mean of a tick column per strategy over the whole run."""
        return tick_mean_per_strategy(self.run_dir, column)

    def point_label(self, point: int) -> str:
        """Human label of a sweep point ('rtt_ms=100'), or the index when unnamed."""
        for entry in self.manifest.get("points", []):
            if int(entry.get("index", -1)) == point and entry.get("label"):
                return str(entry["label"])
        rows = self.episodes.loc[self.episodes["point"] == point, "point_label"]
        return str(rows.iloc[0]) if len(rows) and rows.iloc[0] else f"point {point}"


def ordered_strategies(manifest: dict[str, Any], episodes: pd.DataFrame) -> list[str]:
    """Manifest order first, then any label seen only in the episodes (sorted)."""
    listed = [str(s["label"]) for s in manifest.get("strategies", []) if "label" in s]
    extra = sorted(set(episodes["strategy"].astype(str)) - set(listed))
    return listed + extra


def _read_table(path: Path, schema: pa.Schema) -> pd.DataFrame:
    """A parquet file as a frame, or an empty frame of the schema when absent."""
    table = pq.read_table(path) if path.exists() else schema.empty_table()
    return table.to_pandas()


def read_ticks(
    run_dir: Path, columns: list[str], point: int | None = None, strategy: str | None = None
) -> pd.DataFrame:
    """``columns`` of the run's ticks, in file order, one row group at a time.

    Row groups whose ``point`` statistics exclude ``point`` are not read; each group
    read is cut to the point and strategy before the next, so memory holds the rows
    asked for, not the trace. An absent file gives an empty frame of the columns.
    """
    path = Path(run_dir) / "ticks.parquet"
    keep = [name for name in TICK_SCHEMA.names if name in columns]
    keep += [name for name in columns if name not in keep]  # live mode's extra columns
    if not path.exists():
        return TICK_SCHEMA.empty_table().select(keep).to_pandas()
    wanted = {"point": point is not None, "strategy": strategy is not None}
    read = [*keep, *(name for name, use in wanted.items() if use and name not in keep)]
    with pq.ParquetFile(path) as file:
        pieces = [
            _select(file.read_row_group(i, columns=read), point, strategy).select(keep)
            for i in range(file.num_row_groups)
            if point is None or _may_hold(file.metadata.row_group(i), "point", point)
        ]
        empty = file.schema_arrow.empty_table().select(keep)
    return pa.concat_tables([empty, *pieces]).to_pandas()


def _may_hold(group: pq.RowGroupMetaData, column: str, value: int) -> bool:
    """Whether a row group's statistics allow ``column == value`` (True without them)."""
    for i in range(group.num_columns):
        chunk = group.column(i)
        if chunk.path_in_schema == column:
            stats = chunk.statistics
            if stats is None or not stats.has_min_max:
                return True
            return bool(stats.min <= value <= stats.max)
    return True


#: Columns the analysis derives from each episode row (not stored in episodes.parquet).
DERIVED_COLUMNS = ("hit_rate_ticks", "discarded_per_step")


def with_derived(episodes: pd.DataFrame) -> pd.DataFrame:
    """The episodes with the columns the paper's metrics need in their other reading.

    ``hit_rate_ticks``: the share of control ticks served from the cache (the paper's η
    as "fraction of control steps served from the speculative cache"), beside
    ``hit_rate``'s share per check or request (design.md §5.2); blocking's one action per
    request is no cache, so 0. ``discarded_per_step``: predicted steps discarded (all
    causes) per step executed, NaN when nothing was executed.
    """
    ticks = episodes["ticks"].astype(float).where(episodes["ticks"] > 0)
    cached = (episodes["strategy_kind"] != "blocking").astype(float)
    executed = episodes["pred_executed"].astype(float).where(episodes["pred_executed"] > 0)
    return episodes.assign(
        hit_rate_ticks=cached * episodes["exec_steps"] / ticks,
        discarded_per_step=episodes["pred_discarded"] / executed,
    )


def _select(table: pa.Table, point: int | None, strategy: str | None) -> pa.Table:
    if point is not None:
        table = table.filter(pc.equal(table["point"], point))
    if strategy is not None:
        table = table.filter(pc.equal(table["strategy"], strategy))
    return table


def tick_mean_per_strategy(run_dir: Path, column: str) -> dict[str, float]:
    """The mean of a tick column per strategy over the whole run, summed one row group
    at a time (exact for integer columns: the mean pandas gives of the whole trace)."""
    path = Path(run_dir) / "ticks.parquet"
    if not path.exists():
        return {}
    totals: dict[str, list[int | float]] = {}
    with pq.ParquetFile(path) as file:
        for i in range(file.num_row_groups):
            group = file.read_row_group(i, columns=["strategy", column])
            sums = group.group_by("strategy").aggregate([(column, "sum"), (column, "count")])
            for row in sums.to_pylist():
                total = totals.setdefault(str(row["strategy"]), [0, 0])
                total[0] += row[f"{column}_sum"] or 0
                total[1] += row[f"{column}_count"]
    return {s: total / count for s, (total, count) in totals.items() if count}


def _read_yaml(path: Path) -> dict[str, Any]:
    if not path.exists():
        return {}
    data = yaml.safe_load(path.read_text(encoding="utf-8"))
    return data if isinstance(data, dict) else {}


def _read_json(path: Path) -> dict[str, Any]:
    if not path.exists():
        return {}
    data = json.loads(path.read_text(encoding="utf-8"))
    return data if isinstance(data, dict) else {}


def find_missing(
    manifest: dict[str, Any], episodes: pd.DataFrame, failures: pd.DataFrame
) -> pd.DataFrame:
    """Expected episodes that have no row in episodes.parquet, with the reason.

    The reason is the recorded error when failures.parquet holds the episode, else
    'not written' (an interrupted run). A failure recorded for an episode that was
    later written (a resumed run) does not count as missing.
    """
    expected = pd.DataFrame(manifest.get("expected_episodes", []), columns=EPISODE_KEY)
    columns = [*EPISODE_KEY, "reason"]
    if failures.empty and expected.empty:
        return pd.DataFrame(columns=columns)
    fail = failures[[*EPISODE_KEY, "error"]].rename(columns={"error": "reason"})
    wanted = pd.concat([expected, fail[EPISODE_KEY]]).astype(
        {"point": "int64", "strategy": "str", "replicate": "int64"}
    )
    wanted = wanted.drop_duplicates()
    have = episodes[EPISODE_KEY].astype({"point": "int64", "replicate": "int64"})
    merged = wanted.merge(have, on=EPISODE_KEY, how="left", indicator=True)
    absent = merged.loc[merged["_merge"] == "left_only", EPISODE_KEY]
    fail = fail.astype({"point": "int64", "replicate": "int64"}).drop_duplicates(EPISODE_KEY)
    absent = absent.merge(fail, on=EPISODE_KEY, how="left")
    absent["reason"] = absent["reason"].fillna("not written").astype(str)
    return absent.sort_values(EPISODE_KEY, kind="stable").reset_index(drop=True)[columns]


def load(run_dir: Path | str, *, with_ticks: bool = True) -> Results:
    """Load ``results/<scenario>/<run-id>/`` into a :class:`Results`.

    ``with_ticks=False`` leaves ``ticks`` empty (with its columns): the summary needs
    only the episodes, and a sweep's tick trace can be large.
    """
    root = Path(run_dir)
    if not (root / "episodes.parquet").exists() and not (root / "manifest.json").exists():
        raise FileNotFoundError(f"{root}: no episodes.parquet or manifest.json; not a run folder")
    episodes = _read_table(root / "episodes.parquet", EPISODE_SCHEMA)
    ticks = (
        _read_table(root / "ticks.parquet", TICK_SCHEMA)
        if with_ticks
        else TICK_SCHEMA.empty_table().to_pandas()
    )
    failures = _read_table(root / "failures.parquet", FAILURE_SCHEMA)
    manifest = _read_json(root / "manifest.json")
    episodes = episodes.sort_values(EPISODE_KEY, kind="stable").reset_index(drop=True)
    episodes = with_derived(episodes)
    return Results(
        run_dir=root,
        episodes=episodes,
        ticks=ticks,
        failures=failures,
        scenario=_read_yaml(root / "scenario.yaml"),
        manifest=manifest,
        missing=find_missing(manifest, episodes, failures),
    )
