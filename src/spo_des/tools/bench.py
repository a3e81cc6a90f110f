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
episode returns, and the speedup. (d) The peak resident memory of any worker process
((c) and (d): ``spo_des.tools.bench_sweep``).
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
import os
import pstats
import time
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import TYPE_CHECKING, Any

from spo_des.core.constants import CONTROL_DT_S, PHYSICS_SUBSTEPS
from spo_des.core.seeding import generator
from spo_des.robot.bullet import pb
from spo_des.scenario import load_scenario
from spo_des.sim.verifier import Tube
from spo_des.study.calibrate import Calibrator
from spo_des.study.episode import EpisodeKey, run_episode
from spo_des.study.resources import EpisodeResources
from spo_des.tools.bench_network import print_trace_backlog
from spo_des.tools.bench_quiescence import print_fidelity
from spo_des.tools.bench_results import EPISODES as RESULTS_EPISODES
from spo_des.tools.bench_results import print_results_memory
from spo_des.tools.bench_slice import print_slice
from spo_des.tools.bench_strategy import bench_strategy
from spo_des.tools.bench_sweep import (  # noqa: F401  SWEEP, SWEEP_OVERRIDES: the bench's API
    SWEEP,
    SWEEP_OVERRIDES,
    SWEEP_TARGETS,
    print_sweep,
    shipped_scenario,
)

if TYPE_CHECKING:
    from spo_des.scenario.scenario import Scenario

#: overhead and kernel: (a, b)'s targets; the sweep's are ``bench_sweep.SWEEP_TARGETS``.
TARGETS = {"overhead": 0.15, "kernel": 0.10, **SWEEP_TARGETS}
SCENARIO = shipped_scenario("paper_oracle.yaml")


def _print_strategies(scenario: Scenario, tube: Tube) -> list[float]:
    print(
        f"(a, b) scenario {scenario.name}: task {scenario.task}, {scenario.control.rate_hz:g} Hz,"
        f" {scenario.physics.substeps} substeps/tick, one episode per strategy, one core"
    )
    print(
        f"{'strategy':<12}{'sim s':>7}{'wall s':>8}{'RTF':>8}{'steps':>8}{'physics s':>11}"
        f"{'expert s':>10}{'robot s':>9}{'overhead':>10}{'kernel':>9}"
    )
    import pandas  # noqa: F401  pyarrow imports it on the first table; a worker pays it once

    kernels = []
    for spec in scenario.strategies:
        row = bench_strategy(scenario, tube, spec.label, spec.kind)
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
        " reads and resets, motor commands, contact queries, task evaluation, exact sync's"
        " snapshots and restores); kernel ="
        " (wall − physics − expert − robot)/wall: the event loop, network, cloud, edge,"
        f" strategies and trace, target ≤ {TARGETS['kernel']:.0%}; RTF target ≥ 50× for"
        " blocking and t1sc, ≥ 30× for spo"
    )
    return kernels


def _profile(scenario: Scenario, tube: Tube, label: str) -> None:
    kind = next(s.kind for s in scenario.strategies if s.label == label)
    profiler = cProfile.Profile()
    with EpisodeResources() as resources:
        resources.edge_world(scenario)
        resources.models(scenario)
        profiler.enable()
        run_episode(scenario, EpisodeKey(0, "", label, kind, 0), tube, resources)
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
    tube = Calibrator()(scenario)
    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (a shared machine)")
    _print_strategies(scenario, tube)
    _print_calls()
    print_trace_backlog()
    print_fidelity()
    if not args.no_sweep:
        print_sweep()
    if not args.no_slice:
        print_slice(args.scenario)
    if not args.no_results:
        print_results_memory(args.results_episodes)
    print(f"load average {os.getloadavg()[0]:.1f} at the end")
    if args.profile:
        _profile(scenario, tube, args.profile)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
