"""``make bench``: real-time factor, overhead over bare physics, sweep throughput, memory.

(a) For each strategy on ``stack_blocks`` with the oracle, one episode runs on one
core with its worlds already built (as in a sweep, where a worker reuses them).
(b) Every stepSimulation call of that episode is timed where it is made: the physics
a physics-only loop making the same calls on the same states would cost. Overhead =
(episode wall − physics) / physics; the expert's own time (the oracle policy, queried
on every predicted state) is shown apart, since it is a model cost, not the kernel's.
(c) A short sweep runs on one and on two local worker processes: episodes per second
and the speedup. (d) The peak resident memory of any worker process.
Figures are measured in this one run on a shared machine: compare ratios.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import os
import pstats
import resource
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import pybullet as pb

from spo_des.episode import EpisodeKey, run_episode
from spo_des.executors import LocalProcesses
from spo_des.resources import EpisodeResources
from spo_des.run_folder import RunFolder
from spo_des.runner import plan_jobs, run_jobs
from spo_des.scenario import load_scenario
from spo_des.seeding import generator
from spo_des.study import Calibrator

SCENARIOS = Path(__file__).resolve().parent.parent / "scenarios"
SCENARIO = SCENARIOS / "paper_oracle.yaml"
SWEEP = SCENARIOS / "handover.yaml"
SWEEP_OVERRIDES = [
    "control.max_steps=100",
    "replicates=4",
    "strategies={blocking: {}, nftc: {k: 10}, spo: {}}",
    "report.baselines=[blocking]",
]  # 12 episodes
TARGETS = {"overhead": 0.15, "speedup": 1.7, "rss_mb": 500.0}


class Stopwatch:
    """Accumulated wall time of the calls wrapped by :meth:`wrap`."""

    def __init__(self) -> None:
        self.seconds = 0.0

    def wrap(self, function: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                self.seconds += time.perf_counter() - start

        return timed


class _TimedPolicy:
    """The policy with its ``act`` timed; other attributes pass through."""

    def __init__(self, policy: Any, watch: Stopwatch) -> None:
        self._policy = policy
        self.act = watch.wrap(policy.act)

    def __getattr__(self, name: str) -> Any:
        return getattr(self._policy, name)


class TimedResources(EpisodeResources):
    """Episode resources whose policy is timed, for the expert's share of the wall."""

    def __init__(self) -> None:
        super().__init__()
        self.expert = Stopwatch()
        self._timed: dict[int, tuple[Any, Any]] = {}

    def models(self, scenario: Any) -> tuple[Any, Any]:
        policy, world_model = super().models(scenario)
        if id(policy) not in self._timed:
            self._timed[id(policy)] = (_TimedPolicy(policy, self.expert), world_model)
        return self._timed[id(policy)]

    def __enter__(self) -> TimedResources:
        return self


@contextmanager
def timed_physics() -> Iterator[Stopwatch]:
    """Time every ``pybullet.stepSimulation`` call made inside the block."""
    watch, original = Stopwatch(), pb.stepSimulation
    pb.stepSimulation = watch.wrap(original)
    try:
        yield watch
    finally:
        pb.stepSimulation = original


def bench_strategy(scenario: Any, weights: Any, label: str, kind: str) -> dict[str, float]:
    key = EpisodeKey(0, "", label, kind, 0)
    with TimedResources() as resources:
        # Built and used once before timing, as a sweep's worker has them after its
        # first episode (the expert builds its IK arm on first use).
        world, (policy, world_model) = resources.edge_world(scenario), resources.models(scenario)
        world.reset(generator(0, 0))
        policy.act(world.state()[None, :])
        resources.expert.seconds = 0.0
        robot = _time_robot([world, world_model])
        with timed_physics() as physics:
            start = time.perf_counter()
            result = run_episode(scenario, key, weights, resources)
            wall = time.perf_counter() - start
        expert = resources.expert.seconds
    sim_s = float(result.row["sim_time_s"])
    return {
        "sim_s": sim_s,
        "wall_s": wall,
        "rtf": sim_s / wall,
        "steps": result.physics_steps,
        "physics_s": physics.seconds,
        "expert_s": expert,
        "robot_s": robot.seconds,
        "overhead": (wall - physics.seconds) / physics.seconds,
        "kernel": (wall - physics.seconds - expert - robot.seconds) / physics.seconds,
    }


def _time_robot(holders: list[Any]) -> Stopwatch:
    """Time the robot-side bookkeeping of the edge world and the cloud's replica:
    reading the state vector and evaluating the task (PyBullet queries, geometry)."""
    watch = Stopwatch()
    for holder in holders:
        world = getattr(holder, "world", holder)
        for name in ("state", "evaluate"):
            if hasattr(world, name):
                setattr(world, name, watch.wrap(getattr(world, name)))
    return watch


def _children_peak_rss_mb() -> float:
    """The largest peak RSS of any child process waited for so far (Linux: kB)."""
    return resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0


def _children_cpu_s() -> float:
    usage = resource.getrusage(resource.RUSAGE_CHILDREN)
    return usage.ru_utime + usage.ru_stime


def sweep_throughput(workers: int, jobs: list[Any]) -> tuple[float, float, float]:
    """(episodes per second, worker CPU seconds per episode, peak worker RSS in MB) of
    the jobs on ``workers`` processes; CPU per episode shows what a busy machine hides."""
    cpu_before = _children_cpu_s()
    with tempfile.TemporaryDirectory() as folder:
        start = time.perf_counter()
        summary = run_jobs(RunFolder(Path(folder)), jobs, executor=LocalProcesses(workers))
        wall = time.perf_counter() - start
    if summary.failures:
        raise RuntimeError(f"bench sweep failed: {summary.failures}")
    cpu = (_children_cpu_s() - cpu_before) / len(jobs)
    return len(jobs) / wall, cpu, _children_peak_rss_mb()


def _print_strategies(scenario: Any, weights: Any) -> list[float]:
    print(
        f"(a, b) scenario {scenario.name}: task {scenario.task}, {scenario.control.rate_hz:g} Hz,"
        f" {scenario.control.physics_substeps} substeps/tick, one episode per strategy, one core"
    )
    print(
        f"{'strategy':<12}{'sim s':>7}{'wall s':>8}{'RTF':>8}{'steps':>8}{'physics s':>11}"
        f"{'expert s':>10}{'robot s':>9}{'overhead':>10}{'kernel':>9}"
    )
    import pandas  # noqa: F401  pyarrow imports it on the first table; a worker pays it once

    kernels = []
    for spec in scenario.strategies:
        row = bench_strategy(scenario, weights, spec.label, spec.kind)
        kernels.append(row["kernel"])
        print(
            f"{spec.label:<12}{row['sim_s']:>7.2f}{row['wall_s']:>8.2f}{row['rtf']:>7.1f}×"
            f"{row['steps']:>8d}{row['physics_s']:>11.2f}{row['expert_s']:>10.2f}"
            f"{row['robot_s']:>9.2f}"
            f"{row['overhead']:>10.1%}{row['kernel']:>9.1%}"
        )
    print(
        "  overhead = (wall − physics)/physics, target ≤ "
        f"{TARGETS['overhead']:.0%}; kernel = the same without the expert's and the robot's"
        " bookkeeping time (state reads, task evaluation)"
    )
    return kernels


def _print_sweep() -> None:
    scenario = load_scenario(SWEEP, SWEEP_OVERRIDES)
    jobs = plan_jobs(scenario, Calibrator())
    print(f"\n(c, d) sweep: {scenario.name} with {len(jobs)} episodes of ≤ 100 steps")
    one, cpu_one, rss_one = sweep_throughput(1, jobs)
    two, cpu_two, rss_two = sweep_throughput(2, jobs)
    print(f"  1 worker : {one:6.2f} episodes/s, {cpu_one:.2f} worker CPU s/episode")
    print(f"  2 workers: {two:6.2f} episodes/s, {cpu_two:.2f} worker CPU s/episode,"
          f" speedup {two / one:.2f}×"
          f" (target ≥ {TARGETS['speedup']}× on 2 cores)")  # fmt: skip
    print(f"  peak RSS per worker: {max(rss_one, rss_two):.0f} MB"
          f" (target ≤ {TARGETS['rss_mb']:.0f} MB)")  # fmt: skip


def _profile(scenario: Any, weights: Any, label: str) -> None:
    kind = next(s.kind for s in scenario.strategies if s.label == label)
    profiler = cProfile.Profile()
    with EpisodeResources() as resources:
        resources.edge_world(scenario)
        resources.models(scenario)
        profiler.enable()
        run_episode(scenario, EpisodeKey(0, "", label, kind, 0), weights, resources)
        profiler.disable()
    out = io.StringIO()
    pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(12)
    print(f"\nprofile of one {label} episode (top 12 by own time):")
    print("\n".join(out.getvalue().splitlines()[6:]))


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m spo_des.bench", description=__doc__)
    parser.add_argument("--scenario", type=Path, default=SCENARIO)
    parser.add_argument("--profile", default="", help="strategy to profile (default: none)")
    parser.add_argument("--no-sweep", action="store_true", help="skip (c) and (d)")
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    weights = Calibrator()(scenario)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (a shared machine)")
    _print_strategies(scenario, weights)
    if not args.no_sweep:
        _print_sweep()
        print(f"load average {os.getloadavg()[0]:.1f} at the end")
    if args.profile:
        _profile(scenario, weights, args.profile)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
