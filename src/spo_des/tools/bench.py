"""``make bench``: real-time factor, overhead over bare physics, sweep throughput, memory.

(a) For each strategy on ``stack_blocks`` with the oracle, one episode runs on one
core with its worlds already built and one episode run before (as in a sweep, where a
worker reuses them); of two timed runs, the one with the least wall time is kept.
(b) Every physics step of that episode is timed where it is made (``World.step``, the
only caller of stepSimulation, for the edge world and the oracle's replica): the
physics a physics-only loop making the same calls on the same states would cost.
Overhead = (episode wall − physics) / physics; the expert's own time (the oracle
policy, queried on every predicted state, a model cost rather than the kernel's) and
the robot's other PyBullet work are shown apart, and the kernel's share of the wall is
what is left: wall − physics − expert − robot, over the wall.
(c) A sweep of whole episodes runs on one and on two local worker processes, as
``spo-des run --jobs N`` runs it: episodes per second, the start-up before the first
episode returns, and the speedup. (d) The peak resident memory of any worker process.
(e) The cost of one call of each World method. (f) 100,000 packets through a
backlogged trace-driven link (``--only-network`` runs (f) alone). (g) A fixed
30-episode slice of paper_oracle on two workers, quiescent holds off and on: wall
time, physics share, substeps skipped (``spo_des.tools.bench_slice``). The quiescent holds'
fidelity table comes before (c) (``spo_des.tools.bench_quiescence``). (h) The streamed join
and the report of a synthetic run folder, peak RSS and wall time of each in a child
process (``spo_des.tools.bench_results``; ``--results-episodes`` sets its size, 500 episodes ×
3,000 ticks by default, the issue's 20,000 on request; ``--only-results`` runs (h) alone).
Figures are measured in this one run on a shared machine: compare ratios.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import multiprocessing
import os
import pstats
import resource
import time
from collections.abc import Callable, Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

from spo_des.core.constants import CONTROL_DT_S, PHYSICS_SUBSTEPS
from spo_des.core.seeding import generator
from spo_des.robot.bullet import pb
from spo_des.scenario import load_scenario
from spo_des.study.episode import EpisodeKey, run_episode
from spo_des.study.executors import LocalProcesses
from spo_des.study.resources import EpisodeResources
from spo_des.study.run import Calibrator
from spo_des.study.runner import plan_jobs
from spo_des.tools.bench_network import print_trace_backlog
from spo_des.tools.bench_quiescence import print_fidelity
from spo_des.tools.bench_results import EPISODES as RESULTS_EPISODES
from spo_des.tools.bench_results import print_results_memory
from spo_des.tools.bench_slice import print_slice, timed_run


def shipped_scenario(name: str) -> Path:
    """A scenario file the bench runs. They ship as package data of
    ``spo_des.scenario_files`` (the source tree's ``scenarios/``), so the bench runs
    from an installed wheel as from a checkout; the package is on disk either way."""
    return Path(str(files("spo_des.scenario_files") / name))


SCENARIO = shipped_scenario("paper_oracle.yaml")
SWEEP = shipped_scenario("handover.yaml")
SWEEP_OVERRIDES = [
    "control.max_steps=250",  # about the expert's length on stack_blocks: whole episodes
    "replicates=8",
    "strategies={blocking: {}, nftc: {k: 10}, spo: {}}",
    "report.baselines=[blocking]",
]  # 24 episodes
#: ceiling_share: the sweep's 2-worker speedup as a share of the machine ceiling
#: measured in the same run (two bare stepping loops against one).
TARGETS = {"overhead": 0.15, "kernel": 0.10, "ceiling_share": 0.9, "rss_mb": 500.0}


class Stopwatch:
    """Accumulated wall time of the calls wrapped by :meth:`wrap`; a wrapped call made
    inside another one of the same stopwatch (``evaluate`` reading ``state``) is part
    of the outer call's time, not counted twice."""

    def __init__(self) -> None:
        self.seconds = 0.0
        self._depth = 0

    def wrap(self, function: Callable[..., Any]) -> Callable[..., Any]:
        def timed(*args: Any, **kwargs: Any) -> Any:
            self._depth += 1
            start = time.perf_counter()
            try:
                return function(*args, **kwargs)
            finally:
                self._depth -= 1
                if self._depth == 0:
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
def _timed(worlds: list[Any], names: Sequence[str]) -> Iterator[Stopwatch]:
    """Time the calls of the named methods of these worlds made inside the block."""
    watch = Stopwatch()
    wrapped = [(w, name) for w in worlds for name in names if hasattr(w, name)]
    for world, name in wrapped:
        setattr(world, name, watch.wrap(getattr(world, name)))
    try:
        yield watch
    finally:
        for world, name in wrapped:
            delattr(world, name)  # the class's method again


#: The World methods that are robot-side work but not physics: PyBullet queries and
#: resets, motor commands, the task's geometry.
ROBOT_METHODS = (
    "state",
    "evaluate",
    "set_state",
    "apply",
    "peak_contact_force_n",
    "push",
    "reset",
    "restore_clean",
    "make_fresh",
)


#: Timed runs per strategy; the one with the least wall time is kept (the machine is
#: shared, and a run's figures are only compared with each other).
REPEATS = 2


def bench_strategy(scenario: Any, weights: Any, label: str, kind: str) -> dict[str, float]:
    key = EpisodeKey(0, "", label, kind, 0)
    with TimedResources() as resources:
        # A sweep's worker has its worlds built and has run episodes before.
        world, (policy, world_model) = resources.edge_world(scenario), resources.models(scenario)
        world.reset(generator(0, 0))
        policy.act(world.state()[None, :])
        run_episode(scenario, key, weights, resources)
        # ``World.step`` is the only caller of stepSimulation: timing it per tick
        # (a loop of ``physics_substeps`` calls) costs the timers less than timing
        # every call, and leaves a few µs of loop per tick on the physics side.
        worlds = [getattr(holder, "world", holder) for holder in (world, world_model)]
        runs = []
        for _ in range(REPEATS):
            resources.expert.seconds = 0.0
            with _timed(worlds, ("step",)) as physics, _timed(worlds, ROBOT_METHODS) as robot:
                start = time.perf_counter()
                result = run_episode(scenario, key, weights, resources)
                wall = time.perf_counter() - start
            runs.append((wall, physics.seconds, resources.expert.seconds, robot.seconds))
    wall, physics_s, expert, robot_s = min(runs)
    sim_s = float(result.row["sim_time_s"])
    return {
        "sim_s": sim_s,
        "wall_s": wall,
        "rtf": sim_s / wall,
        "steps": result.physics_steps,
        "physics_s": physics_s,
        "expert_s": expert,
        "robot_s": robot_s,
        "overhead": (wall - physics_s) / physics_s,
        "kernel": (wall - physics_s - expert - robot_s) / wall,
    }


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
        f"{TARGETS['overhead']:.0%}; robot = World calls other than stepSimulation (state"
        " reads and resets, motor commands, contact queries, task evaluation); kernel ="
        " (wall − physics − expert − robot)/wall: the event loop, network, cloud, edge,"
        f" strategies and trace, target ≤ {TARGETS['kernel']:.0%}; RTF target ≥ 50× for"
        " blocking and t1sc, ≥ 30× for spo"
    )
    return kernels


def _print_sweep() -> None:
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
        f" {steady / ceiling:.0%} once started (target ≥ {TARGETS['ceiling_share']:.0%})"
    )
    print(
        "  start = until the first episode returns (spawn, imports, worlds, one episode);"
        " steady = episodes/s after it"
    )
    print(f"  peak RSS per worker: {max(one.peak_rss_mb, two.peak_rss_mb):.0f} MB"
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


def _per_call_us(call: Callable[[], Any], calls: int) -> float:
    call()
    start = time.perf_counter()
    for _ in range(calls):
        call()
    return (time.perf_counter() - start) / calls * 1e6


def _print_calls() -> None:
    """(e) What one call of each World method costs on the stack_blocks cell at reset."""
    from spo_des.robot import World, make_task

    task = make_task("stack_blocks")
    world = World(task, control_dt_s=CONTROL_DT_S, physics_substeps=PHYSICS_SUBSTEPS)
    try:
        world.reset(generator(0, 0))
        state = world.state()
        action = task.expert(state[None, :])[0]

        def fresh_state() -> Any:
            world.apply(action)  # forgets the kept copy, as a step does
            return world.state()

        costs = {
            "World.state(), kept copy": _per_call_us(world.state, 2000),
            "World.set_state()": _per_call_us(lambda: world.set_state(state), 2000),
            "World.evaluate() (state kept)": _per_call_us(world.evaluate, 2000),
            "World.apply()": _per_call_us(lambda: world.apply(action), 2000),
            "World.peak_contact_force_n()": _per_call_us(world.peak_contact_force_n, 2000),
            "the expert, one state": _per_call_us(lambda: task.expert(state[None, :]), 2000),
            "stepSimulation, at rest": _per_call_us(
                lambda: pb.stepSimulation(physicsClientId=world.client), 500
            ),
        }
        read = _per_call_us(fresh_state, 2000) - costs["World.apply()"]
        costs["World.state(), read from PyBullet"] = read
    finally:
        world.close()
        task.close()
    print("\n(e) cost per call, stack_blocks cell at reset (µs)")
    for name, us in costs.items():
        print(f"  {name:<36}{us:8.1f}")


def main(argv: Sequence[str] | None = None, prog: str = "python -m spo_des.tools.bench") -> int:
    parser = argparse.ArgumentParser(
        prog=prog,
        description=(__doc__ or "").replace("``", ""),  # plain text, as every --help
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--scenario", type=Path, default=SCENARIO, metavar="FILE",
                        help="the scenario of (a)-(e) (default: paper_oracle.yaml)")  # fmt: skip
    parser.add_argument("--profile", default="", metavar="STRATEGY",
                        help="strategy to profile (default: none)")  # fmt: skip
    parser.add_argument("--no-sweep", action="store_true", help="skip (c) and (d)")
    parser.add_argument("--only-network", action="store_true", help="run (f) alone")
    parser.add_argument("--no-slice", action="store_true", help="skip (g), the paper_oracle slice")
    parser.add_argument("--only-results", action="store_true", help="run (h) alone")
    parser.add_argument("--no-results", action="store_true", help="skip (h), join and report")
    parser.add_argument(
        "--results-episodes", type=int, default=RESULTS_EPISODES, metavar="N",
        help=f"episodes of (h)'s synthetic folder (default {RESULTS_EPISODES}; the issue's 20000)",
    )  # fmt: skip
    args = parser.parse_args(argv)
    if args.only_network:
        print_trace_backlog()
        return 0
    if args.only_results:
        print_results_memory(args.results_episodes)
        return 0
    scenario = load_scenario(args.scenario)
    weights = Calibrator()(scenario)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (a shared machine)")
    _print_strategies(scenario, weights)
    _print_calls()
    print_trace_backlog()
    print_fidelity()
    if not args.no_sweep:
        _print_sweep()
    if not args.no_slice:
        print_slice(args.scenario)
    if not args.no_results:
        print_results_memory(args.results_episodes)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")
    if args.profile:
        _profile(scenario, weights, args.profile)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
