"""Where episodes run: this process or local worker processes (a Dask cluster:
``spo_des.study.dask_run``; the command line's choice between them: ``spo_des.study.launch``).

An executor takes the jobs and yields one outcome per job as they finish, in any
order; the runner commits each outcome and joins the parts in key order, so the result
bytes never depend on which executor ran them or on how many workers it had.

Building a worker's PyBullet worlds costs about as much as a short episode, so every
executor lets one set of worlds serve many episodes: this process keeps one for the
whole run, a local worker process keeps its own until the run ends, and a Dask worker
keeps one per thread in a worker plugin registered for the run
(``spo_des.study.dask_worker``; the run's side is ``spo_des.study.dask_run``). Every executor
hands out one episode at a time.

Fault injection (``SPO_DES_FAIL_EPISODE``, ``SPO_DES_KILL_EPISODE``,
``SPO_DES_STALL_EPISODE``) is read where the episode runs: ``spo_des.study.faults``.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import multiprocessing
import os
import signal
import sys
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess
from typing import TYPE_CHECKING, Protocol

import pyarrow as pa

from spo_des.core.results import EPISODE_SCHEMA
from spo_des.study.episode import EpisodeKey, run_episode
from spo_des.study.faults import check_injected_fault
from spo_des.study.resources import EpisodeResources

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario
    from spo_des.sim.verifier import Tube

log = logging.getLogger(__name__)

#: Local workers dying this many times with no episode returned in between are not
#: unlucky but broken (they cannot start, say): the run stops instead of respawning.
MAX_DEATHS_IN_A_ROW = 5
_PR_SET_PDEATHSIG = 1  # prctl(2) option: the signal this process gets when its parent ends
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
    """Local workers die one after the other: something is wrong with every one."""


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


class InProcess:
    """Every job in this process, one after the other, with one set of worlds."""

    workers = 1

    def describe(self) -> str:
        return "in-process"

    def run(self, jobs: Sequence[EpisodeJob]) -> Iterator[Outcome]:
        single_threaded()
        with EpisodeResources() as resources:
            for job in jobs:
                yield execute(job, resources)


def serve(connection: Connection, run_pid: int) -> None:
    """A local worker: run each job received on ``connection``, send its outcome back,
    until told to stop (None) or until the run's process is gone (end of file)."""
    _end_with_the_run(run_pid)
    single_threaded()
    # Ctrl-C reaches every process of the terminal's group: the run handles it (it
    # terminates its workers), so a worker does not print a traceback of its own.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # End of file or a broken pipe: the run's process is gone (killed), and nobody
    # would read a result, so the worker ends rather than outlive it.
    with EpisodeResources() as resources, contextlib.suppress(EOFError, OSError):
        while (job := connection.recv()) is not None:
            connection.send(execute(job, resources))


def _end_with_the_run(run_pid: int) -> None:
    """On Linux, have the kernel kill this worker when the run's process ends.

    The closed pipe tells a worker only once its episode is over, and a worker hung in
    a native call never reads it. The signal is sent when the run's thread that started
    this worker ends: runs start their workers from the thread that runs them."""
    prctl = getattr(ctypes.CDLL(None), "prctl", None)
    if prctl is None:  # not Linux: the closed pipe is all there is
        return
    prctl(_PR_SET_PDEATHSIG, int(signal.SIGKILL))
    if os.getppid() != run_pid:  # the run ended before the line above: nobody would read
        os._exit(1)


@dataclass
class _Worker:
    process: BaseProcess
    connection: Connection
    job: EpisodeJob | None = None  # the one it is running


class LocalProcesses:
    """``workers`` spawned processes on this machine, each keeping its worlds for the
    whole run and given its next episode as soon as it returns one, so the load stays
    balanced to the last episode.

    A worker that dies (a crash in a native library, the out-of-memory killer) costs
    only the episode it was running: that one is recorded as a failure, a new worker
    takes the dead one's place, and the run goes on.
    """

    def __init__(self, workers: int, serve: Callable[[Connection, int], None] = serve) -> None:
        self._workers = max(1, workers)
        self._serve = serve  # what a worker runs: ``serve``, or a tool's timed copy of it

    @property
    def workers(self) -> int:
        return self._workers

    def describe(self) -> str:
        return f"local processes ({self._workers})"

    def run(self, jobs: Sequence[EpisodeJob]) -> Iterator[Outcome]:
        pool = _Pool(deque(jobs), self._serve)
        try:
            for _ in range(min(self._workers, len(jobs))):
                pool.start()
            while pool.busy():
                yield from pool.collect()
        finally:
            pool.stop()


class _Pool:
    """The local workers of one run and the jobs they have not been given yet."""

    def __init__(
        self, pending: deque[EpisodeJob], serve: Callable[[Connection, int], None]
    ) -> None:
        self.context = multiprocessing.get_context("spawn")  # no forked PyBullet state
        self.pending = pending
        self.serve = serve
        self.workers: list[_Worker] = []
        self.deaths_in_a_row = 0

    def start(self) -> None:
        """A new worker, given the next pending job."""
        ours, theirs = self.context.Pipe()
        process = self.context.Process(target=self.serve, args=(theirs, os.getpid()), daemon=True)
        process.start()
        theirs.close()  # only the worker holds its end now: its death reads as end of file
        worker = _Worker(process, ours)
        self.workers.append(worker)
        self.give_work(worker)

    def give_work(self, worker: _Worker) -> None:
        worker.job = self.pending.popleft() if self.pending else None
        if worker.job is None:
            return
        try:
            worker.connection.send(worker.job)
        except OSError:  # it died after its last outcome: the job goes back, unrun
            self.pending.appendleft(worker.job)
            self.replace(worker)

    def replace(self, worker: _Worker) -> None:
        """A dead worker's place to a new one, if there is work left."""
        self.workers.remove(worker)
        worker.process.join(timeout=5.0)  # at once: it is dead
        worker.connection.close()
        if self.pending:
            self.start()

    def busy(self) -> list[_Worker]:
        return [worker for worker in self.workers if worker.job is not None]

    def collect(self) -> Iterator[Outcome]:
        """Wait until some worker returns an outcome or dies; the outcomes so known."""
        busy = self.busy()
        ready = set(wait([w.connection for w in busy] + [w.process.sentinel for w in busy]))
        for worker in busy:
            if not ready & {worker.connection, worker.process.sentinel}:
                continue
            job = worker.job
            assert job is not None
            try:
                outcome: Outcome = worker.connection.recv()
            except (EOFError, OSError):
                outcome = _died(job, worker.process)  # reaps it: its exit code is known
                self.deaths_in_a_row += 1
                if self.deaths_in_a_row >= MAX_DEATHS_IN_A_ROW:
                    raise WorkersKeepDying(
                        f"{self.deaths_in_a_row} local worker processes died in a row without"
                        f" returning an episode (last: {outcome[3]}); stopping the run. The"
                        " episodes committed so far are kept (--resume); see the workers'"
                        " error output above"
                    ) from None
                self.replace(worker)
                yield outcome
            else:
                self.deaths_in_a_row = 0
                self.give_work(worker)
                yield outcome

    def stop(self) -> None:
        """Idle workers are told to stop; a busy one (the run was interrupted) is
        terminated, since nobody will commit what it is running."""
        for worker in self.workers:
            if worker.job is not None:
                worker.process.terminate()
                continue
            with contextlib.suppress(OSError):  # already gone
                worker.connection.send(None)
        for worker in self.workers:
            worker.process.join(timeout=5.0)
            if worker.process.is_alive():
                worker.process.kill()
                worker.process.join()
            worker.connection.close()


def _died(job: EpisodeJob, process: BaseProcess) -> Outcome:
    process.join(timeout=5.0)
    message = (
        f"WorkerDied: the worker process (pid {process.pid}) running episode"
        f" {job.key.name} ended with exit code {process.exitcode} before returning it"
    )
    log.warning("%s", message)
    return job.key, None, None, message, (0, 0)
