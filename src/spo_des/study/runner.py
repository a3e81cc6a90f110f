"""Runs every episode of a scenario (all sweep points × strategies × replicates).

Each finished episode is committed as its own part files (by rename), so an
interrupted run — even one killed with SIGKILL — loses at most the episodes in
progress, and a rerun skips what is committed. At the end the parts are joined, in
key order, into ``episodes.parquet`` and ``ticks.parquet``: the bytes do not depend on
the executor, the worker count or the finishing order.
"""

from __future__ import annotations

import logging
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Protocol

import pyarrow as pa

from spo_des.core.results import EPISODE_SCHEMA, FAILURE_SCHEMA, TICK_SCHEMA
from spo_des.core.storage import atomic_write_table, atomic_write_tables, read_table
from spo_des.study.episode import EpisodeKey
from spo_des.study.executors import EpisodeJob, Executor, Outcome, execute
from spo_des.study.local import local_executor
from spo_des.study.run_folder import RunFolder

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario
    from spo_des.sim.verifier import Tube

__all__ = [
    "EpisodeJob",
    "Outcome",
    "Progress",
    "RunSummary",
    "execute",
    "join_parts",
    "plan_jobs",
    "run_jobs",
]

log = logging.getLogger(__name__)

Progress = Callable[[int, int, int], None]  # (done, failed, total)


@dataclass
class RunSummary:
    folder: Path
    total: int
    ran: int
    skipped: int
    failures: list[tuple[str, str]] = field(default_factory=list)  # (episode, last line)
    executor: str = ""
    #: stepSimulation calls of the episodes run (edge and replica), and the edge
    #: substeps quiescent holds did not step (design.md §4.9)
    substeps_stepped: int = 0
    substeps_skipped: int = 0


def plan_jobs(scenario: Scenario, calibrate: Callable[[Scenario], Tube]) -> list[EpisodeJob]:
    """Every episode of the scenario in key order (point, strategy order, replicate),
    each with its point's Tube, settled here once (``study.calibrate.Calibrator``).

    The key (point index, strategy label, replicate) names the episode's part files
    and, without the strategy, its random streams (design.md §6.3), so it must not depend
    on anything but the scenario.
    """
    jobs = []
    for point in scenario.points():
        tube = calibrate(point.scenario)
        for spec in point.scenario.strategies:
            for replicate in range(point.scenario.replicates):
                key = EpisodeKey(point.index, point.label, spec.label, spec.kind, replicate)
                jobs.append(EpisodeJob(key, point.scenario, tube))
    names = [job.key.name for job in jobs]
    if len(set(names)) != len(names):
        raise ValueError("two episodes of the scenario share a name")  # labels are unique
    return jobs


def run_jobs(
    folder: RunFolder,
    jobs: list[EpisodeJob],
    *,
    workers: int | None = None,
    executor: Executor | None = None,
    progress: Progress | None = None,
) -> RunSummary:
    """Run what is not yet committed, commit each episode as it finishes, then join.

    ``executor`` decides where episodes run; without one, ``workers`` local processes
    (the core count by default; one means this process).
    """
    executor = executor or local_executor(workers)
    stale = folder.remove_temporaries()
    if stale:
        log.info("removed %d temporary file(s) left by an interrupted run", stale)
    todo = [job for job in jobs if not folder.has_part(job.key.name)]
    summary = RunSummary(folder.path, len(jobs), 0, len(jobs) - len(todo))
    summary.executor = executor.describe()
    log.info("%d of %d episodes to run on %s", len(todo), len(jobs), summary.executor)
    if progress:
        progress(summary.skipped, 0, len(jobs))
    for outcome in executor.run(todo):
        _commit(folder, outcome, summary)
        if progress:
            failed = len(summary.failures)
            progress(summary.skipped + summary.ran + failed, failed, len(jobs))
    join_parts(folder, jobs)
    return summary


def _commit(folder: RunFolder, outcome: Outcome, summary: RunSummary) -> None:
    key, episode, ticks, error, (stepped, skipped) = outcome
    if episode is None or ticks is None:
        folder.record_failure(key, error)
        last = error.strip().splitlines()[-1] if error.strip() else "unknown error"
        summary.failures.append((key.name, last))
        log.warning("episode %s failed: %s", key.name, last)
    else:
        folder.commit_part(key.name, episode, ticks)
        summary.ran += 1
        summary.substeps_stepped += stepped
        summary.substeps_skipped += skipped


class Planned(Protocol):
    """A planned episode, as the join sees it: its key (an ``EpisodeJob``, say)."""

    @property
    def key(self) -> EpisodeKey: ...


def join_parts(folder: RunFolder, jobs: Sequence[Planned]) -> None:
    """Stream committed parts in key order into the run's result files (design.md §6.4).

    Parts are read one at a time and written in row groups as they come, so memory
    stays flat whatever the number of episodes, and the bytes are those of the parts
    concatenated in key order. Only the planned episodes count: a part left by another
    plan is ignored, so no episode is duplicated. ``failures.parquet`` lists the planned
    episodes that have a failure record and no committed part; it is removed when there
    are none.
    """
    names = [job.key.name for job in jobs if folder.has_part(job.key.name)]
    for kind, result, schema in (
        ("episode", "episodes.parquet", EPISODE_SCHEMA),
        ("ticks", "ticks.parquet", TICK_SCHEMA),
    ):
        parts = (read_table(folder.part_path(name, kind)) for name in names)
        atomic_write_tables(folder.path / result, parts, schema)
    recorded = folder.failures()
    rows = [
        recorded[job.key.name]
        for job in jobs
        if job.key.name in recorded and not folder.has_part(job.key.name)
    ]
    failures = folder.path / "failures.parquet"
    if rows:
        atomic_write_table(failures, pa.Table.from_pylist(rows, schema=FAILURE_SCHEMA))
    else:
        failures.unlink(missing_ok=True)
