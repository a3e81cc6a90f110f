"""Every executor gives the same result bytes: this process, local processes, Dask."""

from __future__ import annotations

import logging

import pyarrow as pa
import pyarrow.parquet as pq
import pytest
from helpers import scenario, table_rows

from spo_des.study.calibrate import Calibrator
from spo_des.study.dask_cluster import DaskCluster
from spo_des.study.executors import MAX_DEATHS_IN_A_ROW, WorkersKeepDying
from spo_des.study.faults import KILL_EPISODE_ENV
from spo_des.study.launch import make_executor
from spo_des.study.local import InProcess, LocalProcesses
from spo_des.study.run_folder import RunFolder
from spo_des.study.runner import plan_jobs, run_jobs

# 2 sweep points × 2 strategies × 1 replicate: 4 short episodes with jitter and outages.
SWEEP = {
    "name": "executors",
    "task": "stack_blocks",
    "control": {"max_steps": 20},
    "network": {"rtt_ms": 60, "jitter_ms": 5},
    "outages": {"sources": [{"kind": "poisson", "rate_hz": 2.0, "duration_ms": 60}]},
    "edge": {"calibration": {"episodes": 1}},
    "strategies": {"blocking": {}, "spo": {"k_min": 2, "k_max": 6, "beta": 1}},
    "replicates": 1,
    "sweep": {"network.rtt_ms": [40, 120]},
}
RESULTS = ("episodes.parquet", "ticks.parquet")


@pytest.fixture(scope="module")
def jobs():
    return plan_jobs(scenario(SWEEP), Calibrator())


def _names(jobs) -> list[str]:
    return [job.key.name for job in jobs]


def _files(folder_path) -> dict[str, bytes]:
    return {name: (folder_path / name).read_bytes() for name in RESULTS}


def _rows(files: dict[str, bytes]) -> list[dict]:
    """The episode rows of result files held in memory."""
    return table_rows(pq.read_table(pa.BufferReader(files["episodes.parquet"])))


def _run(folder_path, jobs, executor):
    folder = RunFolder(folder_path)
    folder.scenario_name = "executors"
    summary = run_jobs(folder, jobs, executor=executor)
    assert (summary.ran, summary.skipped, summary.failures) == (4, 0, [])
    return _files(folder_path)


@pytest.fixture(scope="module")
def reference(jobs, tmp_path_factory):
    return _run(tmp_path_factory.mktemp("in-process"), jobs, InProcess())


def test_the_plan_is_in_key_order(jobs):
    assert [job.key.name for job in jobs] == [
        "p000-blocking-r000",
        "p000-spo-r000",
        "p001-blocking-r000",
        "p001-spo-r000",
    ]
    assert [job.key.point_label for job in jobs] == ["network.rtt_ms=40"] * 2 + [
        "network.rtt_ms=120"
    ] * 2


def test_the_reference_holds_every_episode_in_key_order(reference, tmp_path):
    (tmp_path / "e.parquet").write_bytes(reference["episodes.parquet"])
    episodes = pq.read_table(tmp_path / "e.parquet").to_pydict()
    assert list(zip(episodes["point"], episodes["strategy"], strict=True)) == [
        (0, "blocking"),
        (0, "spo"),
        (1, "blocking"),
        (1, "spo"),
    ]


def test_two_local_processes_give_the_same_bytes(jobs, reference, tmp_path):
    assert _run(tmp_path, jobs, LocalProcesses(2)) == reference


def test_a_dask_local_cluster_gives_the_same_bytes(jobs, reference, tmp_path):
    assert _run(tmp_path, jobs, DaskCluster(2)) == reference


def _killed_on_dask(folder_path, jobs, reference, workers: int, culprit: str) -> None:
    """Only ``culprit`` failed, as a worker death; the others are the reference's rows."""
    folder = RunFolder(folder_path)
    folder.scenario_name = "executors"
    summary = run_jobs(folder, jobs, executor=DaskCluster(workers))
    assert summary.ran == 3
    assert [name for name, _ in summary.failures] == [culprit]
    error = summary.failures[0][1]
    assert error.startswith("WorkerDied: the Dask worker tcp://"), error
    assert f"running episode {culprit} died before returning it (KilledWorker" in error
    expected = {name: row for name, row in zip(_names(jobs), _rows(reference), strict=True)}
    del expected[culprit]
    assert _rows(_files(folder_path)) == list(expected.values())
    parts = {name: folder.has_part(name) for name in _names(jobs)}
    assert parts == {name: name != culprit for name in _names(jobs)}


def test_a_dask_worker_killed_mid_episode_costs_only_that_episode(
    jobs, reference, tmp_path, monkeypatch
):
    """The last episode kills its worker: it alone is recorded as failed, whichever
    episodes were queued on that worker beside it."""
    monkeypatch.setenv(KILL_EPISODE_ENV, "p001-spo-r000")
    _killed_on_dask(tmp_path, jobs, reference, workers=2, culprit="p001-spo-r000")


def test_episodes_queued_on_a_killed_dask_worker_run_again(
    jobs, reference, tmp_path, monkeypatch, caplog
):
    """One single-threaded worker is sent two of the four tasks at once (Dask queues
    the rest), in job order: the first episode kills the worker while the second
    waits on it. Dask blames both; the run blames the one that was running and runs
    the other again, which gives the reference's bytes."""
    monkeypatch.setenv(KILL_EPISODE_ENV, "p000-blocking-r000")
    with caplog.at_level(logging.INFO, logger="spo_des.study.dask_cluster"):
        _killed_on_dask(tmp_path, jobs, reference, workers=1, culprit="p000-blocking-r000")
    again = [r.getMessage() for r in caplog.records if "running it again" in r.getMessage()]
    assert again == ["episode p000-spo-r000 was waiting on a worker that died: running it again"]


def test_local_workers_that_keep_dying_stop_the_run(jobs, monkeypatch):
    """Every episode kills its worker: after a few deaths in a row the run stops with
    a clear error instead of respawning workers for every remaining episode."""
    monkeypatch.setenv(KILL_EPISODE_ENV, ",".join(job.key.name for job in jobs))
    outcomes = []
    with pytest.raises(WorkersKeepDying, match=f"{MAX_DEATHS_IN_A_ROW} local worker processes"):
        for outcome in LocalProcesses(1).run(jobs * 2):  # 8 jobs, all fatal
            outcomes.append(outcome)
    assert len(outcomes) == MAX_DEATHS_IN_A_ROW - 1
    assert all(error.startswith("WorkerDied:") for _, _, _, error, _ in outcomes)


def test_dask_workers_that_keep_dying_stop_the_run(jobs, monkeypatch):
    """Every episode kills its worker: each death costs the episode that was running
    (the one queued beside it runs again), and after a few deaths in a row the run
    stops with a clear error."""
    monkeypatch.setenv(KILL_EPISODE_ENV, ",".join(job.key.name for job in jobs))
    outcomes = []
    # Either the deaths are counted, or (if the nannies stop restarting the worker) the
    # cluster is left without one: both stop the run with a clear error, neither hangs.
    stop = f"{MAX_DEATHS_IN_A_ROW} Dask workers died|no Dask worker has been alive"
    with pytest.raises(WorkersKeepDying, match=stop):
        for outcome in DaskCluster(1).run(jobs * 2):  # 8 jobs, all fatal
            outcomes.append(outcome)
    assert len(outcomes) <= MAX_DEATHS_IN_A_ROW - 1
    assert all(error.startswith("WorkerDied: the Dask worker") for _, _, _, error, _ in outcomes)


def test_make_executor_picks_by_name_and_count():
    assert isinstance(make_executor("local", 1), InProcess)
    assert make_executor("local", 3).describe() == "local processes (3)"
    assert make_executor("dask", 2).describe() == "dask LocalCluster (2 workers)"
    assert (
        make_executor("dask", 2, "tcp://10.0.0.1:8786").describe() == "dask (tcp://10.0.0.1:8786)"
    )
    with pytest.raises(ValueError, match="unknown executor 'ray'"):
        make_executor("ray", 2)
    with pytest.raises(ValueError, match="--scheduler needs --executor dask"):
        make_executor("local", 2, "tcp://10.0.0.1:8786")


def test_a_dask_run_left_without_workers_stops_instead_of_waiting(jobs, monkeypatch):
    """A scheduler with no worker at all (none started, or every one gone): once the
    grace period has passed with no worker, the run stops with a clear error."""
    from distributed import Client, LocalCluster

    from spo_des.study import dask_cluster

    monkeypatch.setattr(dask_cluster, "NO_WORKER_GRACE_S", 0.0)
    monkeypatch.setattr(dask_cluster, "POLL_S", 0.2)
    cluster = LocalCluster(n_workers=0, processes=False, dashboard_address=None)
    stop = pytest.raises(WorkersKeepDying, match="no Dask worker has been alive")
    with cluster, Client(cluster) as client, stop:
        list(dask_cluster.run_on_dask(client, jobs))
