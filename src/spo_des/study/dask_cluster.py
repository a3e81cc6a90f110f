"""Episodes on a Dask cluster: one task per episode, the worlds each worker keeps,
and a dead worker's blame laid where it belongs (``spo_des.study.executors`` says what
an executor is; imported only for a Dask run, so a local one does not pay for
``distributed``).

A worker keeps one set of worlds per thread in a worker plugin registered for the
run (``EpisodeResourcesPlugin``), released when the run unregisters it.

Dask's scheduler does not know which of the tasks it sent to a worker the worker was
executing: when a worker dies, it counts the death against every task *assigned* to
it (``processing``), queued ones included, and after
``distributed.scheduler.allowed-failures`` such deaths it gives a task up as
``KilledWorker``. An episode that kills its worker thus takes down the innocent
episodes that were waiting on that worker with it. So the run keeps its own account:
every task tells the scheduler which worker it starts on, and waits for the
acknowledgement, before the episode runs (``run_job``). When a task comes back as
``KilledWorker``, the run reads what its last worker had started:

- the task had started there: the worker died running it; the episode is recorded
  as a failure (``WorkerDied: …``), as a local worker's death is;
- it had not: it was only queued behind the culprit; it is submitted again, as a new
  task, and gives the bytes it would have given the first time.

The LocalCluster the run starts has ``allowed-failures`` 0, so the run sees every
death at once and the scheduler retries nothing behind its back. A cluster of one's
own (``--scheduler``) keeps its own setting: a culprit may then kill up to that many
more workers before the run sees it, and is then recorded the same way.
"""

from __future__ import annotations

import contextlib
import logging
import threading
import time
import traceback
import uuid
from collections.abc import Iterator, Sequence
from typing import Any

import dask
from dask.typing import Key
from distributed import Client, Future, LocalCluster, WorkerPlugin, get_client, get_worker, wait
from distributed.scheduler import KilledWorker

from spo_des.study.executors import (
    MAX_DEATHS_IN_A_ROW,
    EpisodeJob,
    Outcome,
    WorkersKeepDying,
    execute,
    single_threaded,
)
from spo_des.study.resources import EpisodeResources

log = logging.getLogger(__name__)


class EpisodeResourcesPlugin(WorkerPlugin):
    """One ``EpisodeResources`` per worker thread, kept while the plugin is registered.

    A Dask worker may run tasks on several threads at once, and PyBullet worlds must
    not be shared between episodes in flight, hence one set per thread. The run
    registers the plugin under a name of its own and unregisters it at the end,
    which releases every world on every worker (``teardown``).
    """

    def __init__(self, name: str) -> None:
        self.name = name

    def setup(self, worker: Any) -> None:
        single_threaded()
        self._lock = threading.Lock()
        self._by_thread: dict[int, EpisodeResources] = {}

    def resources(self) -> EpisodeResources:
        with self._lock:
            return self._by_thread.setdefault(threading.get_ident(), EpisodeResources())

    def teardown(self, worker: Any) -> None:
        with self._lock:
            for resources in self._by_thread.values():
                resources.close()
            self._by_thread.clear()


def started_topic(plugin_name: str, worker_address: str) -> str:
    """The scheduler's event topic listing the tasks one worker of a run has started."""
    return f"{plugin_name}-started-{worker_address}"


def run_job(job: EpisodeJob, plugin_name: str) -> Outcome:
    """A Dask task: one episode, with the worlds this worker thread already has.

    Before the episode runs, the task's key is logged on the scheduler under this
    worker's topic, and the scheduler has acknowledged it: should the episode kill
    the worker, the run then knows that this task, and not one queued behind it, was
    running (this module's docstring)."""
    worker = get_worker()
    plugin = worker.plugins[plugin_name]
    assert isinstance(plugin, EpisodeResourcesPlugin)
    topic = started_topic(plugin_name, worker.address)
    get_client().log_event(topic, {"task": worker.get_current_task()})  # waits for the reply
    return execute(job, plugin.resources())


@contextlib.contextmanager
def connected(workers: int, scheduler: str | None) -> Iterator[Client]:
    """A client of the cluster at ``scheduler``, or of a LocalCluster of ``workers``
    single-threaded worker processes started (and closed) for this run."""
    if scheduler:
        with Client(scheduler) as client:
            yield client
        return
    # Every death reaches the run at once, which tells the culprit from its victims.
    with dask.config.set({"distributed.scheduler.allowed-failures": 0}):
        cluster = LocalCluster(
            n_workers=workers,
            threads_per_worker=1,
            processes=True,
            dashboard_address=None,
            silence_logs=logging.WARNING,
        )
    with cluster, Client(cluster) as client:
        yield client


def run_on_dask(client: Client, jobs: Sequence[EpisodeJob]) -> Iterator[Outcome]:
    """Every job's outcome, in the order they finish, with the worlds kept in a worker
    plugin registered for this run only."""
    # A name of this run's own: runs sharing a cluster keep their worlds apart.
    name = f"spo-des-worlds-{uuid.uuid4().hex}"
    client.register_plugin(EpisodeResourcesPlugin(name), name=name)
    try:
        yield from _Tasks(client, name).run(jobs)
    finally:
        with contextlib.suppress(Exception):  # the cluster may be gone already
            client.unregister_worker_plugin(name)


class _Tasks:
    """The run's tasks in flight, and the workers that died since an episode returned."""

    def __init__(self, client: Client, plugin_name: str) -> None:
        self.client = client
        self.plugin_name = plugin_name
        self.jobs: dict[Key, EpisodeJob] = {}  # by task key
        self.started: dict[str, set[Key]] = {}  # task keys started, by dead worker
        self.dead_in_a_row: list[str] = []

    def run(self, jobs: Sequence[EpisodeJob]) -> Iterator[Outcome]:
        # One graph for every job: the scheduler sees them all at once (and queues them
        # if there are many more than threads) instead of one by one, and they start in
        # job order, which is key order. pure=False: two equal jobs (a rerun) must
        # still both run, not be deduplicated.
        futures = self.client.map(run_job, list(jobs), plugin_name=self.plugin_name, pure=False)
        self.jobs = {future.key: job for future, job in zip(futures, jobs, strict=True)}
        pending: set[Future] = set(futures)
        watch = _NoWorkerWatch(self.client)
        while pending:
            try:
                done, not_done = wait(list(pending), timeout=POLL_S, return_when="FIRST_COMPLETED")
            except TimeoutError:
                watch.check(len(pending), len(self.dead_in_a_row))
                continue
            pending = set(not_done)
            for future in sorted(done, key=lambda f: str(f.key)):
                job = self.jobs.pop(future.key)
                outcome = self.outcome(future, job)
                if outcome is None:
                    pending.add(self.submit_again(job))
                else:
                    yield outcome

    def outcome(self, future: Future, job: EpisodeJob) -> Outcome | None:
        """What ``future`` settles, or None if it died innocent and must run again."""
        try:
            outcome: Outcome = future.result()
        except KilledWorker as killed:
            worker = killed.last_worker.address
            self.count_death(worker)
            if future.key not in self.started_on(worker):
                return None
            return _died(job, worker, killed)
        except Exception:  # the task never returned for another reason
            return job.key, None, None, traceback.format_exc(), (0, 0)
        self.dead_in_a_row.clear()
        return outcome

    def submit_again(self, job: EpisodeJob) -> Future:
        again = self.client.submit(run_job, job, self.plugin_name, pure=False)
        self.jobs[again.key] = job
        log.info("episode %s was waiting on a worker that died: running it again", job.key.name)
        return again

    def started_on(self, worker: str) -> set[Key]:
        """The keys of the tasks that a (dead) worker started; final once it is dead.
        The scheduler keeps the latest events of a topic, so the task a worker was
        running when it died, the last it started, is always among them."""
        if worker not in self.started:
            events = self.client.get_events(started_topic(self.plugin_name, worker))
            self.started[worker] = {message["task"] for _, message in events}
        return self.started[worker]

    def count_death(self, worker: str) -> None:
        """One more dead worker (several tasks may report the same one); too many in a
        row with no episode returned mean the workers are broken, not unlucky."""
        if worker in self.dead_in_a_row:
            return
        self.dead_in_a_row.append(worker)
        if len(self.dead_in_a_row) >= MAX_DEATHS_IN_A_ROW:
            raise WorkersKeepDying(
                f"{len(self.dead_in_a_row)} Dask workers died in a row without returning an"
                f" episode (last: {worker}); stopping the run. The episodes committed so"
                " far are kept (--resume); see the workers' logs"
            )


#: How long ``_Tasks.run`` waits for a finished episode before it looks at the workers.
POLL_S = 2.0
#: A run whose cluster has had no live worker for this long stops with an error: workers
#: that die faster than their nannies restart them, or a scheduler whose workers all
#: left, would otherwise leave the run waiting for ever (seen once, on a loaded machine,
#: in the killed-worker test). An adaptive cluster scaling up from zero has this long.
NO_WORKER_GRACE_S = 120.0


class _NoWorkerWatch:
    """Raises once the scheduler has reported no worker for ``NO_WORKER_GRACE_S``.

    Host time, read between episodes by the run's driver, never inside a simulation.
    """

    def __init__(self, client: Client) -> None:
        self.client = client
        self.since: float | None = None

    def check(self, unfinished: int, died: int) -> None:
        if self.client.scheduler_info().get("workers"):
            self.since = None
            return
        now = time.monotonic()
        if self.since is None:
            self.since = now
        elif now - self.since >= NO_WORKER_GRACE_S:
            raise WorkersKeepDying(
                f"no Dask worker has been alive for {NO_WORKER_GRACE_S:.0f} s with {unfinished}"
                f" episode(s) unfinished ({died} worker(s) died since the last episode"
                " returned); stopping the run. The episodes committed so far are kept"
                " (--resume); see the workers' logs"
            )


def _died(job: EpisodeJob, worker: str, killed: KilledWorker) -> Outcome:
    message = (
        f"WorkerDied: the Dask worker {worker} running episode {job.key.name} died"
        f" before returning it (KilledWorker after {killed.allowed_failures + 1} death(s))"
    )
    log.warning("%s", message)
    return job.key, None, None, message, (0, 0)


class DaskCluster:
    """A Dask distributed cluster: the one at ``scheduler``, or a LocalCluster of
    ``workers`` single-threaded worker processes started for this run.

    A worker that dies costs only the episode it was running; the episodes that were
    queued on it run again elsewhere (this module's docstring)."""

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

    def run(self, jobs: Sequence[EpisodeJob]) -> Iterator[Outcome]:
        with connected(self._workers, self._scheduler) as client:
            yield from run_on_dask(client, jobs)
