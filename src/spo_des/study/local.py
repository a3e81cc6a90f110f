"""Episodes on this machine: in this process, or in local worker processes.

This process keeps one set of worlds for the whole run; a local worker process keeps
its own until the run ends (``spo_des.study.executors`` says what an executor is).
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import multiprocessing
import os
import signal
from collections import deque
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection, wait
from multiprocessing.process import BaseProcess

from spo_des.study.executors import (
    MAX_DEATHS_IN_A_ROW,
    EpisodeJob,
    Executor,
    Outcome,
    WorkersKeepDying,
    execute,
    single_threaded,
)
from spo_des.study.resources import EpisodeResources

log = logging.getLogger(__name__)

_PR_SET_PDEATHSIG = 1  # prctl(2) option: the signal this process gets when its parent ends


def local_executor(workers: int | None = None) -> Executor:
    """``workers`` local processes (the core count by default); one means this process."""
    count = workers if workers is not None else (os.cpu_count() or 1)
    return InProcess() if count <= 1 else LocalProcesses(count)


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
