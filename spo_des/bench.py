"""``make bench``: the real-time factor and the kernel's overhead over bare physics.

For each strategy on ``stack_blocks`` with the oracle, one episode is run on one core
and timed; then a physics-only loop makes the same number of stepSimulation calls on
the same scene. Overhead = (episode wall − physics-only wall) / physics-only wall.
Figures are measured in this one run; the machine is shared, so compare ratios.
"""

from __future__ import annotations

import argparse
import cProfile
import io
import pstats
import time
from collections.abc import Sequence
from pathlib import Path

import pybullet as pb

from spo_des.episode import EpisodeKey, run_episode
from spo_des.scenario import load_scenario
from spo_des.seeding import generator
from spo_des.study import Calibrator

SCENARIO = Path(__file__).resolve().parent.parent / "scenarios" / "paper_oracle.yaml"


def physics_only_s(scenario, steps: int) -> float:
    """Wall time of ``steps`` bare stepSimulation calls on the task's scene."""
    from spo_des.robot import World, make_task

    world = World(
        make_task(scenario.task),
        control_dt_s=1.0 / scenario.control.rate_hz,
        physics_substeps=scenario.control.physics_substeps,
    )
    try:
        world.reset(generator(0, 0))
        client = world.client
        start = time.perf_counter()
        for _ in range(steps):
            pb.stepSimulation(physicsClientId=client)
        return time.perf_counter() - start
    finally:
        world.close()


def bench_strategy(scenario, weights, label: str, kind: str) -> dict[str, float]:
    key = EpisodeKey(0, "", label, kind, 0)
    start = time.perf_counter()
    result = run_episode(scenario, key, weights)
    wall = time.perf_counter() - start
    physics = physics_only_s(scenario, result.physics_steps)
    sim_s = float(result.row["sim_time_s"])
    return {
        "sim_s": sim_s,
        "wall_s": wall,
        "rtf": sim_s / wall,
        "steps": result.physics_steps,
        "physics_s": physics,
        "overhead": (wall - physics) / physics,
    }


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m spo_des.bench", description=__doc__)
    parser.add_argument("--scenario", type=Path, default=SCENARIO)
    parser.add_argument("--profile", default="spo", help="strategy to profile ('' for none)")
    args = parser.parse_args(argv)
    scenario = load_scenario(args.scenario)
    weights = Calibrator()(scenario)
    print(
        f"scenario {scenario.name}: task {scenario.task}, {scenario.control.rate_hz:g} Hz, "
        f"{scenario.control.physics_substeps} substeps/tick, one episode per strategy, one core"
    )
    print(
        f"{'strategy':<18}{'sim s':>8}{'wall s':>8}{'RTF':>8}{'steps':>9}"
        f"{'physics s':>11}{'overhead':>10}"
    )
    for spec in scenario.strategies:
        row = bench_strategy(scenario, weights, spec.label, spec.kind)
        print(
            f"{spec.label:<18}{row['sim_s']:>8.2f}{row['wall_s']:>8.2f}{row['rtf']:>7.1f}×"
            f"{row['steps']:>9d}{row['physics_s']:>11.2f}{row['overhead']:>9.1%}"
        )
    if args.profile:
        kind = next(s.kind for s in scenario.strategies if s.label == args.profile)
        profiler = cProfile.Profile()
        profiler.enable()
        run_episode(scenario, EpisodeKey(0, "", args.profile, kind, 0), weights)
        profiler.disable()
        out = io.StringIO()
        pstats.Stats(profiler, stream=out).sort_stats("tottime").print_stats(12)
        print(f"\nprofile of one {args.profile} episode (top 12 by own time):")
        print("\n".join(out.getvalue().splitlines()[6:]))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
