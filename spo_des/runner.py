"""Runs every episode of a scenario (all sweep points × strategies × replicates).

Each finished episode is committed as its own part files (by rename), so an
interrupted run loses at most the episodes in progress and ``resume`` skips what is
committed. At the end the parts are joined, in key order, into ``episodes.parquet``
and ``ticks.parquet``: the bytes do not depend on the worker count or finishing order.
"""

from __future__ import annotations

import logging
import multiprocessing
import traceback
from collections.abc import Callable, Iterator
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import pyarrow as pa

from spo_des.episode import EpisodeKey, run_episode
from spo_des.resources import EpisodeResources
from spo_des.results import EPISODE_SCHEMA, FAILURE_SCHEMA, TICK_SCHEMA
from spo_des.run_folder import RunFolder
from spo_des.storage import atomic_write_table, read_table

log = logging.getLogger(__name__)

Progress = Callable[[int, int, int], None]  # (done, failed, total)
MAX_BATCH = 5


@dataclass(frozen=True)
class EpisodeJob:
    key: EpisodeKey
    scenario: Any  # the sweep point's Scenario
    weights: Any


@dataclass
class RunSummary:
    folder: Path
    total: int
    ran: int
    skipped: int
    failures: list[tuple[str, str]] = field(default_factory=list)


def plan_jobs(scenario: Any, calibrate: Callable[[Any], Any]) -> list[EpisodeJob]:
    """Every episode of the scenario in key order (point, strategy order, replicate)."""
    jobs = []
    for point in scenario.points():
        weights = calibrate(point.scenario)
        for spec in point.scenario.strategies:
            for replicate in range(point.scenario.replicates):
                key = EpisodeKey(point.index, point.label, spec.label, spec.kind, replicate)
                jobs.append(EpisodeJob(key, point.scenario, weights))
    return jobs


Outcome = tuple[EpisodeKey, pa.Table | None, pa.Table | None, str]


def execute(job: EpisodeJob, resources: EpisodeResources) -> Outcome:
    """Run one job; an exception becomes a failure record, not a crash."""
    try:
        result = run_episode(job.scenario, job.key, job.weights, resources)
    except Exception:  # the sweep goes on; the error is recorded with its traceback
        return job.key, None, None, traceback.format_exc()
    episode = pa.Table.from_pylist([result.row], schema=EPISODE_SCHEMA)
    return job.key, episode, result.ticks, ""


def execute_batch(batch: list[EpisodeJob]) -> list[Outcome]:
    """Run a few jobs in one worker, sharing its PyBullet worlds between them."""
    with EpisodeResources() as resources:
        return [execute(job, resources) for job in batch]


def batches(jobs: list[EpisodeJob], workers: int) -> list[list[EpisodeJob]]:
    """Consecutive jobs in groups: big enough to amortise building worlds, small enough
    that the workers stay busy to the end and the progress bar moves."""
    size = max(1, min(MAX_BATCH, len(jobs) // (4 * max(1, workers))))
    return [jobs[i : i + size] for i in range(0, len(jobs), size)]


def _worker_init() -> None:
    try:
        import torch

        torch.set_num_threads(1)
    except ImportError:
        pass


def _results(jobs: list[EpisodeJob], workers: int) -> Iterator[Outcome]:
    if workers <= 1:
        with EpisodeResources() as resources:
            for job in jobs:
                yield execute(job, resources)
        return
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(workers, mp_context=context, initializer=_worker_init) as pool:
        futures = [pool.submit(execute_batch, batch) for batch in batches(jobs, workers)]
        for future in as_completed(futures):
            yield from future.result()


def run_jobs(
    folder: RunFolder, jobs: list[EpisodeJob], *, workers: int, progress: Progress | None = None
) -> RunSummary:
    """Run what is not yet committed, commit each episode as it finishes, then join."""
    todo = [job for job in jobs if not folder.has_part(job.key.name)]
    summary = RunSummary(folder.path, len(jobs), 0, len(jobs) - len(todo))
    done = summary.skipped
    if progress:
        progress(done, 0, len(jobs))
    for key, episode, ticks, error in _results(todo, workers):
        if episode is None:
            folder.record_failure(key, error)
            summary.failures.append((key.name, error.strip().splitlines()[-1]))
        else:
            folder.commit_part(key.name, episode, ticks)
            summary.ran += 1
        done += 1
        if progress:
            progress(done, len(summary.failures), len(jobs))
    join_parts(folder, jobs)
    return summary


def join_parts(folder: RunFolder, jobs: list[EpisodeJob]) -> None:
    """Concatenate committed parts in key order into the run's two result files."""
    names = [job.key.name for job in jobs if folder.has_part(job.key.name)]
    episodes = [read_table(folder.part_path(name, "episode")) for name in names]
    ticks = [read_table(folder.part_path(name, "ticks")) for name in names]
    atomic_write_table(folder.path / "episodes.parquet", _concat(episodes, EPISODE_SCHEMA))
    atomic_write_table(folder.path / "ticks.parquet", _concat(ticks, TICK_SCHEMA))
    failures = folder.failures()
    if failures:
        keyed = {name: row for name, row in failures.items() if not folder.has_part(name)}
        rows = [keyed[name] for name in sorted(keyed)]
        atomic_write_table(
            folder.path / "failures.parquet", pa.Table.from_pylist(rows, schema=FAILURE_SCHEMA)
        )


def _concat(tables: list[pa.Table], schema: pa.Schema) -> pa.Table:
    if not tables:
        return schema.empty_table()
    return pa.concat_tables(tables).combine_chunks()
