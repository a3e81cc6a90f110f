"""``make bench`` (g): a fixed slice of paper_oracle as a user runs it, with its physics share.

Replicates 0 and 1 of every task and strategy of ``paper_oracle.yaml`` (3 × 5 × 2 = 30
episodes) run as ``spo-des run --jobs 2`` runs them, with quiescent holds off and then
on (design.md §4.9). ``control.time_limit_s`` is cut to ``SLICE_TIME_LIMIT_S`` so the
slice takes minutes, not the full study's half hour: that caps the blocking and T1SC
episodes of insert and groceries, which would otherwise run 95 s and 300 s of
simulated time. Each worker times its ``World.step`` calls (edge and replica) in the
worker process, so the physics share is that of the workers' own episode time.
"""

from __future__ import annotations

import tempfile
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from multiprocessing.connection import Connection
from pathlib import Path
from typing import Any

from spo_des.scenario import load_scenario
from spo_des.study.calibrate import Calibrator
from spo_des.study.executors import EpisodeJob, Outcome, execute, single_threaded
from spo_des.study.local import LocalProcesses
from spo_des.study.resources import EpisodeResources
from spo_des.study.run_folder import RunFolder
from spo_des.study.runner import plan_jobs, run_jobs

SLICE_REPLICATES = 2
SLICE_TIME_LIMIT_S = 60
SLICE_WORKERS = 2


def timed_serve(connection: Connection, run_pid: int) -> None:
    """``executors.serve`` with every ``World.step`` of this worker timed: each outcome
    goes back with (physics seconds, episode seconds) appended."""
    from spo_des.robot import World

    single_threaded()
    spent = [0.0]
    step = World.step

    def timed_step(world: World) -> None:
        start = time.perf_counter()
        step(world)
        spent[0] += time.perf_counter() - start

    World.step = timed_step  # type: ignore[method-assign]  # this worker process only
    with EpisodeResources() as resources:
        while (job := connection.recv()) is not None:
            spent[0] = 0.0
            start = time.perf_counter()
            outcome = execute(job, resources)
            connection.send((*outcome, spent[0], time.perf_counter() - start))


class TimedWorkers:
    """Local workers running ``timed_serve``; the outcomes pass on as the runner expects."""

    def __init__(self, workers: int) -> None:
        self._executor = LocalProcesses(workers, serve=timed_serve)
        self.workers = workers
        self.physics_s = 0.0
        self.episode_s = 0.0

    def describe(self) -> str:
        return f"timed {self._executor.describe()}"

    def run(self, jobs: Sequence[EpisodeJob]) -> Iterator[Outcome]:
        for timed in self._executor.run(jobs):
            if len(timed) == 7:  # a worker's death comes back as a plain outcome
                *outcome, physics_s, episode_s = timed
                self.physics_s += physics_s
                self.episode_s += episode_s
                timed = tuple(outcome)
            yield timed


@dataclass
class SliceFigures:
    wall_s: float
    episodes: int
    physics_share: float  # of the workers' episode time
    substeps_stepped: int
    substeps_skipped: int


def slice_jobs(scenario_path: Path, skip_holds: bool) -> list[EpisodeJob]:
    overrides = [
        f"replicates={SLICE_REPLICATES}",
        f"control.time_limit_s={SLICE_TIME_LIMIT_S}",
        f"control.quiescence.skip_holds={'true' if skip_holds else 'false'}",
    ]
    return plan_jobs(load_scenario(scenario_path, overrides), Calibrator())


def timed_run(jobs: list[Any], executor: Any, what: str) -> tuple[Any, float, float]:
    """``jobs`` on ``executor`` into a throwaway run folder, as ``spo-des run`` would:
    (the summary, the ``perf_counter`` reading at the start, the wall seconds). A failed
    episode makes the figures meaningless, so it is an error naming ``what`` ran."""
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        summary = run_jobs(RunFolder(Path(folder)), jobs, executor=executor)
        wall = time.perf_counter() - start
    if summary.failures:
        raise RuntimeError(f"{what} failed: {summary.failures}")
    return summary, start, wall


def run_slice(jobs: list[EpisodeJob], workers: int = SLICE_WORKERS) -> SliceFigures:
    executor = TimedWorkers(workers)
    summary, _, wall = timed_run(jobs, executor, "bench slice")
    return SliceFigures(
        wall_s=wall,
        episodes=len(jobs),
        physics_share=executor.physics_s / executor.episode_s,
        substeps_stepped=summary.substeps_stepped,
        substeps_skipped=summary.substeps_skipped,
    )


def print_slice(scenario_path: Path) -> dict[bool, Any]:
    print(
        f"\n(g) paper_oracle slice: replicates 0-{SLICE_REPLICATES - 1} of 3 tasks × 5 strategies,"
        f" time limit {SLICE_TIME_LIMIT_S} s, {SLICE_WORKERS} workers, as `spo-des run`"
    )
    print(f"{'quiescent holds':<17}{'wall s':>8}{'episodes':>10}{'physics share':>15}"
          f"{'substeps stepped':>18}{'skipped':>10}")  # fmt: skip
    figures = {}
    for skip in (False, True):
        f = figures[skip] = run_slice(slice_jobs(scenario_path, skip))
        label = "on" if skip else "off"
        print(f"{label:<17}{f.wall_s:>8.1f}{f.episodes:>10d}{f.physics_share:>15.1%}"
              f"{f.substeps_stepped:>18,d}{f.substeps_skipped:>10,d}")  # fmt: skip
    print(f"  off / on wall: {figures[False].wall_s / figures[True].wall_s:.2f}×")
    return figures
