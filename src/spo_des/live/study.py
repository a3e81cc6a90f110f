"""``spo-des live``: every episode of a scenario, live, one after another, into a run folder.

The folder is a DES run folder (design.md §6.4): the same planned episodes, committed
part by part (an interrupted live study resumes), joined into ``episodes.parquet`` and
``ticks.parquet`` with the DES's columns. The ticks carry two more: ``tick_late_ms``
(the tick's real start − n·Δt) and ``tick_busy_ms`` (the edge's wall time inside the
tick). The manifest says ``mode: live``, the server and the shaper.
"""

from __future__ import annotations

import contextlib
import os
import subprocess
import sys
import threading
import time
import traceback
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
import pyarrow as pa
import pyarrow.parquet as pq

from spo_des.core.results import EPISODE_SCHEMA
from spo_des.core.service_profile import PROFILE_SCHEMA, write_profile
from spo_des.core.storage import atomic_write_json, atomic_write_table, read_table
from spo_des.live.auth import EdgeKeys
from spo_des.live.edge import run_live_episode
from spo_des.live.transport import ServerLost
from spo_des.study.resources import EpisodeResources
from spo_des.study.run import open_run
from spo_des.study.run_folder import RunFolder
from spo_des.study.runner import join_parts

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario

PROFILE_FILE = "service_profile.parquet"  # the server's: the rollouts' compute
EDGE_PROFILE_FILE = "edge_profile.parquet"  # the edge's: real send to the reply's arrival
#: How long ``--serve-local`` waits for its server to load the models and bind: a cap
#: far above the tens of seconds a start takes on a loaded machine, not a measure.
SERVER_START_S = 300.0


@dataclass
class LiveSummary:
    folder: Path
    total: int
    ran: int = 0
    skipped: int = 0
    failures: list[tuple[str, str]] = field(default_factory=list)
    late_ms: dict[str, float] = field(default_factory=dict)  # p50, p99, max over the run


@dataclass
class LocalServer:
    address: str
    process: subprocess.Popen[str]


@contextlib.contextmanager
def local_server(
    scenario_path: Path,
    overrides: Sequence[str],
    profile: Path | None,
    keys: Path | None = None,
    stderr: Any = None,
) -> Iterator[LocalServer]:
    """A ``spo-des serve`` child process on a free loopback port, stopped at the end
    (with ``keys``, a ``DIR/server`` folder: admitting only its edges)."""
    command = [sys.executable, "-m", "spo_des.cli", "serve", str(scenario_path)]
    command += ["--bind", "tcp://127.0.0.1:*"]
    for override in overrides:
        command += ["--set", override]
    if profile is not None:
        command += ["--profile", str(profile)]
    if keys is not None:
        command += ["--keys", str(keys)]
    child = subprocess.Popen(
        command,
        stdout=subprocess.PIPE,
        stderr=stderr,
        text=True,
        env={**os.environ, "PYTHONUNBUFFERED": "1"},
    )
    try:
        yield LocalServer(_wait_for_address(child), child)
    finally:
        if child.poll() is None:
            child.terminate()
            try:
                child.wait(timeout=30)
            except subprocess.TimeoutExpired:
                child.kill()
                child.wait()


def _wait_for_address(child: subprocess.Popen[str], within_s: float = SERVER_START_S) -> str:
    """The address the child prints once it serves (``serving NAME on ADDRESS``), read in
    a thread so that a child that prints nothing is given up on after ``within_s``."""
    assert child.stdout is not None
    fd = child.stdout.fileno()
    found: list[str] = []

    def read() -> None:
        for line in _lines(fd):  # stops at the address: the rest is the caller's to read
            if line.startswith("serving ") and " on " in line:
                found.append(line.rsplit(" on ", 1)[1].strip())
                return

    reader = threading.Thread(target=read, name="serve-local-start", daemon=True)
    reader.start()
    reader.join(within_s)
    if found:
        return found[0]
    if reader.is_alive():  # still reading: nothing came within the cap
        child.kill()
        child.wait()
        raise ServerLost(f"the local server printed no address within {within_s:g} s")
    try:  # its output ended without an address: it is exiting
        status = child.wait(timeout=within_s)
    except subprocess.TimeoutExpired:
        child.kill()
        status = child.wait()
    raise ServerLost(f"the local server did not start (exit status {status})")


def _lines(fd: int) -> Iterator[str]:
    """The lines of ``fd``, read a byte at a time: nothing past a line is taken from it."""
    line = bytearray()
    while byte := os.read(fd, 1):
        line += byte
        if byte == b"\n":
            yield line.decode()
            line.clear()


def run_live(
    scenario: Scenario,
    out_dir: Path,
    *,
    address: str,
    shaper: str = "scenario",
    overrides: Sequence[str] = (),
    progress: Callable[[int, int, int], None] | None = None,
    report: bool = True,
    keys: EdgeKeys | None = None,
) -> LiveSummary:
    """Run (or resume) ``scenario`` live against ``address``; stops at a lost server."""
    live = {"server": address, "shaper": shaper}
    folder, planned, info = open_run(scenario, out_dir, overrides, mode="live", live=live)
    folder.remove_temporaries()
    todo = [job for job in planned if not folder.has_part(job.key.name)]
    summary = LiveSummary(out_dir, len(planned), skipped=len(planned) - len(todo))
    started = time.time()  # the manifest's timing only
    if progress:
        progress(summary.skipped, 0, summary.total)
    with EpisodeResources() as resources:
        for job in todo:
            try:
                episode = run_live_episode(
                    job.scenario, job.key, job.tube, resources, address, shaper=shaper,
                    keys=keys,
                )  # fmt: skip
            except ServerLost as error:
                folder.record_failure(job.key, traceback.format_exc())
                summary.failures.append((job.key.name, str(error)))
                break
            table = pa.Table.from_pylist([episode.row], schema=EPISODE_SCHEMA)
            hops = pa.Table.from_pylist(episode.hops, schema=PROFILE_SCHEMA)
            atomic_write_table(folder.part_path(job.key.name, "hops"), hops)
            folder.commit_part(job.key.name, table, episode.ticks)
            summary.ran += 1
            if progress:
                progress(summary.skipped + summary.ran, 0, summary.total)
    join_parts(folder, planned)
    _join_hops(folder, planned)
    summary.late_ms = lateness(out_dir)
    info["timings"] = {"wall_s": round(time.time() - started, 3), "ran": summary.ran}
    info["live"]["tick_late_ms"] = summary.late_ms
    atomic_write_json(out_dir / "manifest.json", info)
    if report and not summary.failures:
        from spo_des.analysis import write_report

        write_report(out_dir)
    return summary


def _join_hops(folder: RunFolder, planned: Sequence[Any]) -> None:
    """Every committed episode's hops, in key order, as one profile (design.md §2.8)."""
    parts = [folder.part_path(job.key.name, "hops") for job in planned]
    tables = [read_table(path) for path in parts if path.exists()]
    rows = [row for table in tables for row in table.to_pylist()]
    if rows:
        write_profile(folder.path / EDGE_PROFILE_FILE, rows)


def lateness(out_dir: Path) -> dict[str, float]:
    """p50, p99 and max of the run's tick lateness (ms), over every tick."""
    ticks = out_dir / "ticks.parquet"
    if not ticks.exists():
        return {}
    if "tick_late_ms" not in pq.read_schema(ticks).names:
        return {}
    table = pq.read_table(ticks, columns=["tick_late_ms"])  # the one column it needs
    if table.num_rows == 0:
        return {}
    late = np.asarray(table.column("tick_late_ms").to_numpy(), dtype=np.float64)
    return {
        "p50": round(float(np.percentile(late, 50)), 4),
        "p99": round(float(np.percentile(late, 99)), 4),
        "max": round(float(late.max()), 4),
    }
