"""The per-tick trace, kept column by column and turned into an Arrow table at the end."""

from __future__ import annotations

from typing import Any

import pyarrow as pa

from spo_des.results import TICK_SCHEMA

_TRACE_COLUMNS = [f.name for f in TICK_SCHEMA if f.name not in ("point", "strategy", "replicate")]


class TickTrace:
    """Appends one row per control tick; ``t_s`` is derived from the integer µs time."""

    def __init__(self) -> None:
        self.columns: dict[str, list[Any]] = {name: [] for name in _TRACE_COLUMNS}

    def append(self, *, t_us: int, **values: Any) -> None:
        self.columns["t_s"].append(t_us / 1_000_000)
        for name, value in values.items():
            self.columns[name].append(value)

    def __len__(self) -> int:
        return len(self.columns["tick"])

    def to_table(self, *, point: int, strategy: str, replicate: int) -> pa.Table:
        n = len(self)
        data: dict[str, Any] = {
            "point": [point] * n,
            "strategy": [strategy] * n,
            "replicate": [replicate] * n,
            **self.columns,
        }
        return pa.Table.from_pydict(data, schema=TICK_SCHEMA)
