"""Where episodes run: this process, local worker processes, or a Dask cluster.

An executor takes batches of jobs and yields one outcome per job as they finish, in
any order; the runner commits each outcome and joins the parts in key order, so the
result bytes never depend on which executor ran them or on how many workers it had.
Jobs are batched so that a worker builds its PyBullet worlds once per batch.

Fault injection: ``SPO_DES_FAIL_EPISODE`` (comma-separated episode names such as
``p001-spo-r000``) makes those episodes raise inside the worker, so the failure path
can be exercised on a real run; it is read where the episode runs, never elsewhere.
"""

from __future__ import annotations

import logging
import multiprocessing
import os
import sys
import traceback
from collections.abc import Iterator, Sequence
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from typing import Any, Protocol

import pyarrow as pa

from spo_des.episode import EpisodeKey, run_episode
from spo_des.resources import EpisodeResources
from spo_des.results import EPISODE_SCHEMA

log = logging.getLogger(__name__)

FAIL_EPISODE_ENV = "SPO_DES_FAIL_EPISODE"
EXECUTORS = ("local", "dask")
#: Math libraries use one thread per worker: workers are the parallelism, and a
#: thread count that differs between executors could change float summation order.
_THREAD_ENV = ("OMP_NUM_THREADS", "MKL_NUM_THREADS", "OPENBLAS_NUM_THREADS")


@dataclass(frozen=True)
class EpisodeJob:
    key: EpisodeKey
    scenario: Any  # the sweep point's Scenario
    weights: Any


#: (key, episode row table, ticks table, traceback); the tables are None when it failed.
Outcome = tuple[EpisodeKey, pa.Table | None, pa.Table | None, str]


class InjectedFault(RuntimeError):
    """Raised for an episode named in ``SPO_DES_FAIL_EPISODE``."""


def _check_injected_fault(key: EpisodeKey) -> None:
    names = {name.strip() for name in os.environ.get(FAIL_EPISODE_ENV, "").split(",")}
    if key.name in names:
        raise InjectedFault(f"fault injected by {FAIL_EPISODE_ENV} for episode {key.name}")


def execute(job: EpisodeJob, resources: EpisodeResources) -> Outcome:
    """Run one job; an exception becomes a failure record, not a crash."""
    try:
        _check_injected_fault(job.key)
        result = run_episode(job.scenario, job.key, job.weights, resources)
    except Exception:  # the sweep goes on; the error is recorded with its traceback
        return job.key, None, None, traceback.format_exc()
    # A fleet episode has one row and one tick table per robot; a lone robot, one.
    rows = result.rows or [result.row]
    ticks = pa.concat_tables(result.robot_ticks) if result.robot_ticks else result.ticks
    episode = pa.Table.from_pylist(rows, schema=EPISODE_SCHEMA)
    return job.key, episode, ticks, ""


def single_threaded() -> None:
    """Pin math libraries to one thread in the process that runs episodes."""
    for name in _THREAD_ENV:
        os.environ.setdefault(name, "1")
    torch = sys.modules.get("torch")
    if torch is not None:
        torch.set_num_threads(1)


def execute_batch(batch: Sequence[EpisodeJob]) -> list[Outcome]:
    """Run a few jobs in one worker, sharing its PyBullet worlds between them."""
    single_threaded()
    with EpisodeResources() as resources:
        return [execute(job, resources) for job in batch]


class Executor(Protocol):
    """Runs batches of jobs and yields every job's outcome as soon as it is known."""

    @property
    def workers(self) -> int: ...

    def describe(self) -> str: ...

    def run(self, batches: Sequence[Sequence[EpisodeJob]]) -> Iterator[Outcome]: ...


class InProcess:
    """Every job in this process, one after the other, with one set of worlds."""

    workers = 1

    def describe(self) -> str:
        return "in-process"

    def run(self, batches: Sequence[Sequence[EpisodeJob]]) -> Iterator[Outcome]:
        single_threaded()
        with EpisodeResources() as resources:
            for batch in batches:
                for job in batch:
                    yield execute(job, resources)


class LocalProcesses:
    """A pool of ``workers`` spawned processes on this machine."""

    def __init__(self, workers: int) -> None:
        self._workers = max(1, workers)

    @property
    def workers(self) -> int:
        return self._workers

    def describe(self) -> str:
        return f"local processes ({self._workers})"

    def run(self, batches: Sequence[Sequence[EpisodeJob]]) -> Iterator[Outcome]:
        context = multiprocessing.get_context("spawn")  # no forked PyBullet state
        pool = ProcessPoolExecutor(self._workers, mp_context=context, initializer=single_threaded)
        try:
            futures = [pool.submit(execute_batch, list(batch)) for batch in batches]
            for future in as_completed(futures):
                yield from future.result()
        finally:
            pool.shutdown(wait=True, cancel_futures=True)


class DaskCluster:
    """A Dask distributed cluster: the one at ``scheduler``, or a LocalCluster of
    ``workers`` single-threaded worker processes started for this run."""

    def __init__(self, workers: int, scheduler: str | None = None) -> None:
        self._workers = max(1, workers)
        self._scheduler = scheduler

    @property
    def workers(self) -> int:
        return self._workers

    def describe(self) -> str:
        if self._scheduler:
            return f"dask ({self._scheduler})"
        return f"dask LocalCluster ({self._workers} workers)"

    def run(self, batches: Sequence[Sequence[EpisodeJob]]) -> Iterator[Outcome]:
        from distributed import Client, LocalCluster, as_completed

        cluster = None
        if self._scheduler:
            client = Client(self._scheduler)
        else:
            cluster = LocalCluster(
                n_workers=self._workers,
                threads_per_worker=1,
                processes=True,
                dashboard_address=None,
                silence_logs=logging.WARNING,
            )
            client = Client(cluster)
        try:
            # pure=False: two equal batches (a rerun) must still run, not be deduplicated
            futures = [client.submit(execute_batch, list(b), pure=False) for b in batches]
            for future in as_completed(futures):
                yield from future.result()
        finally:
            client.close()
            if cluster is not None:
                cluster.close()


def make_executor(
    kind: str = "local", workers: int | None = None, scheduler: str | None = None
) -> Executor:
    """The executor the command line names; ``workers`` defaults to the core count."""
    count = workers if workers is not None else (os.cpu_count() or 1)
    if kind == "dask":
        return DaskCluster(count, scheduler)
    if kind != "local":
        raise ValueError(f"unknown executor {kind!r}; expected one of {', '.join(EXECUTORS)}")
    if scheduler:
        raise ValueError("--scheduler needs --executor dask")
    return InProcess() if count <= 1 else LocalProcesses(count)
