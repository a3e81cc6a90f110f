"""Independent scenes over worker processes: a DAgger round's episodes, the model card's
closed-loop scenes.

Every scene is seeded on its own and starts from a world reset from its seed, so which
worker runs it, and after which other scene, changes nothing: the results come back in
the scenes' order, byte for byte those of one process (tested). A worker builds its own
task, world and policy from plain data (the network, its head and view, the collection's
physics), never from the parent's objects: a task may hold a kinematics client that
does not survive a pickle.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass
from functools import partial
from typing import Any

from spo_des.models.protocols import Policy
from spo_des.models.runtime.learned import LearnedPolicy, PolicyView, command_layer
from spo_des.models.runtime.mlp import NormalisedMLP
from spo_des.models.training.demonstrations import CollectConfig
from spo_des.models.training.workers import ordered_map
from spo_des.robot import World, make_task

#: ``job(world, policy, item)``: one scene; a module-level function (workers import it).
Job = Callable[[World, Policy, Any], Any]

#: Below this many ticks per worker, starting one (~5 s: spawn re-imports PyBullet and
#: torch) costs more than it saves; a tick of a scene costs 1–5 ms.
TICKS_PER_WORKER = 4000


@dataclass(frozen=True)
class Driver:
    """A policy as plain data: its network, its head and its view (``recipe.policy_of``)."""

    model: NormalisedMLP
    head: str
    view: str

    def policy(self, task: Any) -> LearnedPolicy:
        return LearnedPolicy(
            self.model, PolicyView(task, self.view), command_layer(task, self.head)
        )


@dataclass(frozen=True)
class Workers:
    """How scenes may run in parallel: ``jobs`` processes, each with its own world (the
    ``physics`` of a collection) and its own copy of the ``driver``'s policy."""

    jobs: int
    driver: Driver
    physics: CollectConfig


def scene_jobs(jobs: int, scenes: int, max_ticks: int) -> int:
    """Workers worth starting for ``scenes`` of up to ``max_ticks`` each (at most ``jobs``)."""
    return max(1, min(jobs, scenes, scenes * max_ticks // TICKS_PER_WORKER))


def run_scenes(
    job: Job,
    items: Sequence[Any],
    policy: Policy,
    world: World,
    *,
    workers: Workers | None = None,
    progress: Callable[[int], Any] | None = None,
) -> list[Any]:
    """``job`` on every item, in order: with ``policy`` in ``world`` here, or, given
    ``workers`` (more than one), in contiguous batches, one world and one copy of the
    policy (``workers.driver``) per worker."""
    jobs = 1 if workers is None else min(workers.jobs, len(items))
    if jobs <= 1 or workers is None:
        out = []
        for item in items:
            out.append(job(world, policy, item))
            if progress:
                progress(1)
        return out
    size = -(-len(items) // jobs)
    batches = [list(items[i : i + size]) for i in range(0, len(items), size)]
    run = partial(_batch, job, driver=workers.driver, physics=workers.physics)
    found = ordered_map(run, batches, jobs, progress, len)
    return [result for batch in found for result in batch]


def _batch(job: Job, items: list[Any], *, driver: Driver, physics: CollectConfig) -> list[Any]:
    """One worker's scenes, in one world of its own."""
    task = make_task(physics.task)
    world = World(
        task,
        control_dt_s=physics.control_dt_s,
        physics_substeps=physics.physics_substeps,
        solver_iterations=physics.solver_iterations,
        contact_erp=physics.contact_erp,
    )
    try:
        policy = driver.policy(task)
        return [job(world, policy, item) for item in items]
    finally:
        world.close()
        task.close()
