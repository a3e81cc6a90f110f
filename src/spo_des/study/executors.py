"""The one executor interface of a study: a job, its outcome, and how one job runs.

An executor takes the jobs and yields one outcome per job as they finish, in any
order; the runner commits each outcome and joins the parts in key order, so the result
bytes never depend on which executor ran them or on how many workers it had. Two
implementations sit side by side above this module: this process or local worker
processes (``spo_des.study.local``), and a Dask cluster (``spo_des.study.dask_cluster``);
the command line chooses between them (``spo_des.study.launch``).

Building a worker's PyBullet worlds costs about as much as a short episode, so every
executor lets one set of worlds serve many episodes, and hands out one episode at a
time. Fault injection (``SPO_DES_FAIL_EPISODE``, ``SPO_DES_KILL_EPISODE``,
``SPO_DES_STALL_EPISODE``) is read where the episode runs: ``spo_des.study.faults``.
"""

from __future__ import annotations

import os
import sys
import traceback
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import pyarrow as pa

from spo_des.core.results import EPISODE_SCHEMA
from spo_des.study.episode import EpisodeKey, run_episode
from spo_des.study.faults import check_injected_fault
from spo_des.study.resources import EpisodeResources

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario
    from spo_des.sim.verifier import Tube

#: Workers (local or Dask) dying this many times with no episode returned in between are
#: not unlucky but broken (they cannot start, say): the run stops instead of respawning.
MAX_DEATHS_IN_A_ROW = 5
#: Math libraries use one thread per worker: workers are the parallelism, and a
#: thread count that differs between executors could change float summation order.
_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


@dataclass(frozen=True)
class EpisodeJob:
    """One episode to run: its key, its sweep point's scenario and that point's Tube."""

    key: EpisodeKey
    scenario: Scenario
    tube: Tube


#: (key, episode row table, ticks table, traceback, physics substeps (stepped, skipped));
#: the tables are None when it failed. The counts go to the manifest, not the tables,
#: so a run's result bytes do not depend on them.
Outcome = tuple[EpisodeKey, pa.Table | None, pa.Table | None, str, tuple[int, int]]


class WorkersKeepDying(RuntimeError):
    """Workers die one after the other: something is wrong with every one."""


def execute(job: EpisodeJob, resources: EpisodeResources) -> Outcome:
    """Run one job; an exception becomes a failure record, not a crash."""
    try:
        check_injected_fault(job.key)
        result = run_episode(job.scenario, job.key, job.tube, resources)
    except Exception:  # the sweep goes on; the error is recorded with its traceback
        return job.key, None, None, traceback.format_exc(), (0, 0)
    # One row and one tick table per robot (a lone robot is a fleet of one).
    ticks = pa.concat_tables(result.robot_ticks)
    episode = pa.Table.from_pylist(result.rows, schema=EPISODE_SCHEMA)
    return job.key, episode, ticks, "", (result.physics_steps, result.physics_skipped)


def single_threaded() -> None:
    """Pin math libraries to one thread in the process that runs episodes."""
    for name in _THREAD_ENV:
        os.environ.setdefault(name, "1")
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


class Executor(Protocol):
    """Runs jobs and yields every job's outcome as soon as it is known."""

    @property
    def workers(self) -> int: ...

    def describe(self) -> str: ...

    def run(self, jobs: Sequence[EpisodeJob]) -> Iterator[Outcome]: ...
