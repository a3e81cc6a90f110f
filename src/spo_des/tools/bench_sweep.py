"""``make bench`` (c) and (d): a sweep of whole episodes on one and two local workers,
the machine's ceiling for it, and the workers' peak memory (``spo_des.tools.bench``).
"""

from __future__ import annotations

import multiprocessing
import resource
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

from spo_des.core.constants import CONTROL_DT_S, PHYSICS_SUBSTEPS
from spo_des.core.seeding import generator
from spo_des.robot.bullet import pb
from spo_des.scenario import load_scenario
from spo_des.study.calibrate import Calibrator
from spo_des.study.local import LocalProcesses
from spo_des.study.runner import plan_jobs
from spo_des.tools.bench_slice import timed_run


def shipped_scenario(name: str) -> Path:
    """A scenario file the bench runs. They ship as package data of
    ``spo_des.scenario_files`` (the source tree's ``scenarios/``), so the bench runs
    from an installed wheel as from a checkout; the package is on disk either way."""
    return Path(str(files("spo_des.scenario_files") / name))


SWEEP = shipped_scenario("handover.yaml")
SWEEP_OVERRIDES = [
    "control.max_steps=250",  # about the expert's length on stack_blocks: whole episodes
    "replicates=8",
    "strategies={blocking: {}, nftc: {k: 10}, spo: {}}",
    "report.baselines=[blocking]",
]  # 24 episodes
#: ceiling_share: the sweep's 2-worker speedup as a share of the machine ceiling
#: measured in the same run (two bare stepping loops against one).
SWEEP_TARGETS = {"ceiling_share": 0.9, "rss_mb": 500.0}


def _children_peak_rss_mb() -> float:
    """The largest peak RSS of any child process waited for so far (Linux: kB)."""
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


@dataclass
class SweepFigures:
    wall_s: float
    episodes: int
    start_s: float  # until the first episode came back: worker start-up, worlds, one episode
    steady: float  # episodes per second from the first episode's return to the last's
    cpu_per_episode: float  # worker CPU seconds: what a busy machine's wall time hides
    peak_rss_mb: float

    @property
    def rate(self) -> float:
        return self.episodes / self.wall_s


class _Clocked:
    """An executor whose outcomes are time-stamped as they come back."""

    def __init__(self, executor: LocalProcesses) -> None:
        self._executor = executor
        self.workers = executor.workers
        self.returned: list[float] = []

    def describe(self) -> str:
        return self._executor.describe()

    def run(self, jobs: Sequence[Any]) -> Iterator[Any]:
        for outcome in self._executor.run(jobs):
            self.returned.append(time.perf_counter())
            yield outcome


def sweep_throughput(workers: int, jobs: list[Any]) -> SweepFigures:
    """The jobs run as ``spo-des run --jobs workers`` would run them."""
    cpu_before = _children_cpu_s()
    executor = _Clocked(LocalProcesses(workers))
    _, start, wall = timed_run(jobs, executor, "bench sweep")
    first, last = executor.returned[0], executor.returned[-1]
    return SweepFigures(
        wall_s=wall,
        episodes=len(jobs),
        start_s=first - start,
        steady=(len(jobs) - 1) / (last - first),
        cpu_per_episode=(_children_cpu_s() - cpu_before) / len(jobs),
        peak_rss_mb=_children_peak_rss_mb(),
    )


CEILING_STEPS = 12_000  # stepSimulation calls per loop, about 1.5 s alone


def _stepping_loop(barrier: Any, results: Any, steps: int) -> None:
    """A bare PyBullet loop on the stack_blocks cell: no kernel, no Python around it."""
    from spo_des.robot import World, make_task

    task = make_task("stack_blocks")
    world = World(task, control_dt_s=CONTROL_DT_S, physics_substeps=PHYSICS_SUBSTEPS)
    world.reset(generator(0, 0))
    barrier.wait()  # the loops of one measurement start together
    start = time.perf_counter()
    for _ in range(steps):
        pb.stepSimulation(physicsClientId=world.client)
    results.put(time.perf_counter() - start)
    world.close()
    task.close()


def machine_ceiling(steps: int = CEILING_STEPS, repeats: int = 3) -> list[float]:
    """Two bare stepping loops at once against one alone: the speedup this machine's
    cores give PyBullet itself (shared caches, memory bandwidth and the host's
    scheduling take their share), the most any sweep of it can reach. ``repeats``
    measurements: on a shared machine one varies by a third."""
    return [_ceiling_once(steps) for _ in range(repeats)]


def _ceiling_once(steps: int) -> float:
    context = multiprocessing.get_context("spawn")
    seconds = {}
    for count in (1, 2):
        barrier, results = context.Barrier(count), context.Queue()
        loops = [
            context.Process(target=_stepping_loop, args=(barrier, results, steps))
            for _ in range(count)
        ]
        for loop in loops:
            loop.start()
        seconds[count] = max(results.get() for _ in loops)
        for loop in loops:
            loop.join()
    return 2.0 * seconds[1] / seconds[2]


def print_sweep() -> None:
    """(c, d): the sweep on one and two workers, against the machine's ceiling."""
    scenario = load_scenario(SWEEP, SWEEP_OVERRIDES)
    jobs = plan_jobs(scenario, Calibrator())
    print(f"\n(c, d) sweep: {scenario.name}, {len(jobs)} episodes of ≤ 250 steps, as `spo-des run`")
    print(f"{'workers':<9}{'wall s':>8}{'episodes/s':>12}{'start s':>9}{'steady/s':>10}"
          f"{'CPU s/episode':>15}")  # fmt: skip
    figures = {}
    for workers in (1, 2):
        f = figures[workers] = sweep_throughput(workers, jobs)
        print(f"{workers:<9}{f.wall_s:>8.2f}{f.rate:>12.2f}{f.start_s:>9.2f}{f.steady:>10.2f}"
              f"{f.cpu_per_episode:>15.2f}")  # fmt: skip
    one, two = figures[1], figures[2]
    ceilings = machine_ceiling()
    ceiling = float(np.median(ceilings))
    whole, steady = two.rate / one.rate, two.steady / one.steady
    print(
        f"  speedup 2 vs 1 worker: {whole:.2f}× over the whole sweep (start-up included),"
        f" {steady:.2f}× once started"
    )
    print(
        f"  machine ceiling: two bare stepSimulation loops at once run {ceiling:.2f}× as"
        f" fast as one alone ({CEILING_STEPS} steps each, no simulator around them; median"
        f" of {', '.join(f'{c:.2f}' for c in ceilings)})"
    )
    print(
        f"  share of the ceiling: {whole / ceiling:.0%} over the whole sweep,"
        f" {steady / ceiling:.0%} once started (target ≥ {SWEEP_TARGETS['ceiling_share']:.0%})"
    )
    print(
        "  start = until the first episode returns (spawn, imports, worlds, one episode);"
        " steady = episodes/s after it"
    )
    print(f"  peak RSS per worker: {max(one.peak_rss_mb, two.peak_rss_mb):.0f} MB"
          f" (target ≤ {SWEEP_TARGETS['rss_mb']:.0f} MB)")  # fmt: skip
