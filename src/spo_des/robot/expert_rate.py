"""``python -m spo_des.robot.expert_rate``: each task's expert at zero delay, over many seeds.

The issue's bar is ≥ 95% success over 50 seeds, within the paper's step caps; this
module measures it (too slow for the test suite) and the per-tick cost of the expert
and of a world step. It reads the host clock only to report those costs, never inside
a simulation.
"""

from __future__ import annotations

import argparse
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass

import numpy as np

from spo_des.core.constants import CONTACT_ERP, CONTROL_DT_S, PHYSICS_SUBSTEPS, SOLVER_ITERATIONS
from spo_des.robot import TASKS, World, make_task
from spo_des.robot.physics import PhysicsConfig

#: The paper's caps: 600 steps for stack and insert, 3000 for groceries.
CAP_TICKS = {"stack_blocks": 600, "insert_onto_square_peg": 600, "put_groceries_in_cupboard": 3000}


@dataclass(frozen=True)
class Outcome:
    """One seeded episode of the expert at zero delay."""

    seed: int
    success: bool
    ticks: int
    subgoals_done: int
    expert_s: float
    step_s: float


def run_seed(task_name: str, seed: int, physics: PhysicsConfig | None = None) -> Outcome:
    """Expert in the loop from ``reset(default_rng(seed))`` until success or the cap,
    in a world stepped as ``physics`` says (the defaults without it)."""
    physics = physics or PhysicsConfig()
    task = make_task(task_name)
    world = World(task, control_dt_s=CONTROL_DT_S, **physics.world_kwargs())
    world.reset(np.random.default_rng(seed))
    expert_s = step_s = 0.0
    success, done, ticks = False, 0, 0
    try:
        while not success and ticks < CAP_TICKS.get(task_name, 600):
            ticks += 1
            t0 = time.perf_counter()
            action = task.expert(world.state()[None, :])[0]
            t1 = time.perf_counter()
            world.apply(action)
            world.step()
            step_s += time.perf_counter() - t1
            expert_s += t1 - t0
            success, done = world.evaluate()
    finally:
        world.close()
        task.close()
    return Outcome(seed, success, ticks, done, expert_s / ticks, step_s / ticks)


def _run(args: tuple[str, int, PhysicsConfig]) -> Outcome:
    return run_seed(*args)


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m spo_des.robot.expert_rate")
    parser.add_argument("tasks", nargs="*", default=sorted(TASKS), help="default: every task")
    parser.add_argument("--seeds", type=int, default=50, help="seeds 0 … N−1")
    parser.add_argument("--jobs", type=int, default=1)
    parser.add_argument("--substeps", type=int, default=PHYSICS_SUBSTEPS, help="physics.substeps")
    parser.add_argument(
        "--solver-iterations", type=int, default=SOLVER_ITERATIONS, help="physics.solver_iterations"
    )
    parser.add_argument(
        "--contact-erp", type=float, default=CONTACT_ERP, help="physics.contact_erp"
    )
    args = parser.parse_args(argv)
    physics = PhysicsConfig(args.substeps, args.solver_iterations, args.contact_erp)
    for name in args.tasks:
        jobs = [(name, seed, physics) for seed in range(args.seeds)]
        with ProcessPoolExecutor(max_workers=args.jobs) as pool:
            outcomes = list(pool.map(_run, jobs))
        ok = [o for o in outcomes if o.success]
        failed = [o.seed for o in outcomes if not o.success]
        ticks = np.mean([o.ticks for o in ok]) if ok else float("nan")
        print(
            f"{name} [physics {physics.label()}]: {len(ok)}/{len(outcomes)} succeeded "
            f"({100 * len(ok) / len(outcomes):.0f}%), "
            f"mean ticks on success {ticks:.1f}, failed seeds {failed}; per tick "
            f"expert {1e3 * np.mean([o.expert_s for o in outcomes]):.2f} ms, "
            f"step {1e3 * np.mean([o.step_s for o in outcomes]):.2f} ms"
        )
        for o in outcomes:
            if not o.success:
                print(f"  seed {o.seed}: {o.subgoals_done} sub-goals after {o.ticks} ticks")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
