"""Episode metrics (design.md §5) from the edge's tallies and the chunks' own counts."""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from spo_des.core.messages import Chunk
from spo_des.network.path import Element, Unwired
from spo_des.sim.cache import EdgeCache
from spo_des.sim.counters import Counters

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario


@dataclass
class Accounting:
    """Where every predicted step went: each is executed or discarded for one cause."""

    generated_chunks: list[Chunk] = field(default_factory=list)
    bytes_down: int = 0
    lost: int = 0
    left_at_end: int = 0

    def meter(self) -> ChunkMeter:
        """The path element that counts every chunk the cloud sends down (before the link)."""
        return ChunkMeter(self)

    def lost_chunk(self, chunk: Chunk) -> None:
        """The downlink lost ``chunk``: every step of it is discarded."""
        self.lost += chunk.horizon
        chunk.discarded += chunk.horizon

    def close(self, cache: EdgeCache) -> None:
        """At the episode's end: what is still cached or in flight is discarded."""
        self.left_at_end = cache.left_at_end()
        for chunk in self.generated_chunks:
            unused = chunk.unused()
            if unused:
                chunk.discarded += unused
                self.left_at_end += unused

    @property
    def generated(self) -> int:
        return sum(chunk.horizon for chunk in self.generated_chunks)

    @property
    def executed(self) -> int:
        return sum(chunk.executed for chunk in self.generated_chunks)


class ChunkMeter:
    """Counts each reply into ``Accounting`` (generated steps, bytes down), then passes it on."""

    def __init__(self, accounting: Accounting) -> None:
        self.accounting = accounting
        self.out: Element = Unwired("chunk meter")

    def put(self, chunk: Chunk) -> None:
        self.accounting.generated_chunks.append(chunk)
        self.accounting.bytes_down += chunk.size_bytes()
        self.out.put(chunk)


def _percentile(values: list[float], q: float) -> float:
    return float(np.percentile(values, q)) if values else math.nan


def peak_accel_jerk(joint_vel: Any, dt_s: float, ticks: Any = None) -> tuple[float, float]:
    """Peak |acceleration| (rad/s²) and |jerk| (rad/s³) over ticks and arm joints.

    Finite differences of the executed joint velocities sampled once per tick (not of
    the substeps in between); tick n's acceleration is (v_n − v_{n−1})/Δt. The arm
    starts at rest, so the acceleration before the first tick is taken as zero.
    ``ticks`` (a boolean mask) restricts the peaks to some ticks, e.g. the holds.
    """
    velocities = np.asarray(joint_vel, dtype=np.float64)
    if len(velocities) < 2:
        return math.nan, math.nan
    accel = np.diff(velocities, axis=0) / dt_s
    jerk = np.diff(accel, axis=0, prepend=np.zeros((1, accel.shape[1]))) / dt_s
    if ticks is not None:
        mask = np.asarray(ticks, dtype=bool)
        if not mask.any():
            return math.nan, math.nan
        accel, jerk = accel[mask], jerk[mask]
    return float(np.max(np.abs(accel))), float(np.max(np.abs(jerk)))


def episode_row(
    *,
    scenario: Scenario,
    key: Any,
    task: Any,
    edge: Any,
    bytes_up: int,
    counters: Counters,
    accounting: Accounting,
    cloud: Any,
    outage_us: int,
    rate_hz: float,
    epsilon: float,
    robot: int = 0,
    cloud_span_us: int = 0,
) -> dict[str, Any]:
    """One row of ``episodes.parquet`` (column order and types: results.EPISODE_SCHEMA)."""
    dt_s = 1.0 / rate_hz
    peak_accel, peak_jerk = peak_accel_jerk(edge.joint_vel, dt_s)
    hold_accel, hold_jerk = peak_accel_jerk(edge.joint_vel, dt_s, edge.held)
    return {
        **_outcome_columns(scenario, key, task, edge, dt_s),
        **_prediction_columns(counters, accounting, edge, bytes_up),
        "cloud_busy_s": cloud.busy_us / 1e6,
        "outage_s": outage_us / 1e6,
        "epsilon_base": float(epsilon),
        **_discard_columns(counters, accounting),
        "safe_stop": scenario.edge.safe_stop,
        "peak_joint_accel_rad_s2": peak_accel,
        "peak_joint_jerk_rad_s3": peak_jerk,
        "peak_contact_force_n": float(edge.peak_contact_force_n),
        "hold_peak_joint_accel_rad_s2": hold_accel,
        "hold_peak_joint_jerk_rad_s3": hold_jerk,
        **_cloud_columns(cloud, cloud_span_us),
        **edge.deviation.columns(),
        "robot": robot,
        **edge.detection.columns(),
    }


def _outcome_columns(
    scenario: Scenario, key: Any, task: Any, edge: Any, dt_s: float
) -> dict[str, Any]:
    """Which episode it was, and how it ended."""
    ticks = edge.ticks
    return {
        "scenario": scenario.name,
        "point": key.point,
        "point_label": key.point_label,
        "strategy": key.strategy,
        "strategy_kind": key.kind,
        "replicate": key.replicate,
        "task": task.name,
        "success": bool(edge.success),
        "subgoals_done": int(edge.subgoals_done),
        "subgoals_total": int(task.n_subgoals),
        "end_reason": edge.end_reason,
        "ticks": ticks,
        "sim_time_s": ticks * dt_s,
        "exec_steps": edge.exec_steps,
        "idle_s": (ticks - edge.exec_steps) * dt_s,
    }


def _prediction_columns(
    counters: Counters, accounting: Accounting, edge: Any, bytes_up: int
) -> dict[str, Any]:
    """The checks, the requests, and where the predicted steps went."""
    checked = counters.hits + counters.misses + counters.empty_requests
    discarded = (
        counters.flushed
        + counters.stale
        + counters.superseded
        + counters.merged
        + accounting.lost
        + accounting.left_at_end
    )
    staleness = edge.staleness_ms
    return {
        "hits": counters.hits,
        "misses": counters.misses,
        "empty_requests": counters.empty_requests,
        "hit_rate": counters.hits / checked if checked else math.nan,
        "requests": counters.requests,
        "mean_K": float(np.mean(counters.horizons)) if counters.horizons else math.nan,
        "pred_generated": accounting.generated,
        "pred_executed": accounting.executed,
        "pred_discarded": discarded,
        "e_max": max(counters.errors) if counters.errors else math.nan,
        "e_p95": _percentile(counters.errors, 95),
        "staleness_p50_ms": _percentile(staleness, 50),
        "staleness_p99_ms": _percentile(staleness, 99),
        "bytes_up": bytes_up,
        "bytes_down": accounting.bytes_down,
    }


def _discard_columns(counters: Counters, accounting: Accounting) -> dict[str, Any]:
    """The discarded steps by cause (design.md §5.3)."""
    return {
        "pred_flushed": counters.flushed,
        "pred_stale": counters.stale,
        "pred_superseded": counters.superseded,
        "pred_merged": counters.merged,
        "pred_lost": accounting.lost,
        "pred_left_at_end": accounting.left_at_end,
    }


def _cloud_columns(cloud: Any, span_us: int) -> dict[str, Any]:
    """The shared cloud's load over the fleet's episode (the same in every robot's row)."""
    delays_ms = [delay / 1000.0 for delay in cloud.queue_delays_us]
    capacity_us = cloud.slots.capacity * span_us
    return {
        "cloud_utilisation": cloud.busy_us / capacity_us if capacity_us else math.nan,
        "queue_delay_p50_ms": _percentile(delays_ms, 50),
        "queue_delay_p99_ms": _percentile(delays_ms, 99),
        "mean_batch_size": float(np.mean(cloud.batch_sizes)) if cloud.batch_sizes else math.nan,
    }
